//! The pick: which of the faces that are due render this frame, within the budget.
//!
//! Pure data in, indices out, so that the bound on staleness is tested without a GPU.
//!
//! Each due face has a priority `p = lateness · (1 + K · w)`, where `lateness` is the face's
//! age (frames since it last rendered) over its period (1 for `EveryFrame` and `OnChange`,
//! `n` for `Interval(n)`), and `w ∈ [0, 1]` its demand (how much of what the cameras see
//! samples it) relative to the most demanded face of the frame; faces never rendered come
//! first. The highest priorities are taken while the budget holds (faces and texels).
//!
//! **No face starves.** A due face's priority grows at least by one per frame of waiting
//! while every face taken instead had a priority at least as high, so it cannot have waited
//! much longer than `1 + K` times the others' turns. With `n` due faces of period 1, a budget
//! of `B` faces per frame, and [`DEMAND_GAIN`] `K = 3`, every due face renders within
//! `⌈(1 + K) · n / B⌉ + 1` frames (checked below on random demands, and in the render tests
//! over hundreds of frames of a many-probe scene); with equal demands the pick is a
//! round-robin and the bound is `⌈n / B⌉`.

/// How much more often the most demanded face renders than an equally late unseen one (`K`).
pub const DEMAND_GAIN: f32 = 3.0;

/// One face that is due this frame.
#[derive(Clone, Copy, Debug)]
pub(super) struct Due {
    /// Frames since the face last rendered; `None` if it never did.
    pub age: Option<u32>,
    /// Its update period in frames (≥ 1).
    pub period: u32,
    /// Demand relative to the frame's most demanded face, in `[0, 1]`.
    pub demand: f32,
    /// Texels it renders (its resolution squared).
    pub texels: u64,
}

impl Due {
    fn priority(&self) -> f32 {
        match self.age {
            None => f32::INFINITY,
            Some(age) => {
                age as f32 / self.period.max(1) as f32 * (1.0 + DEMAND_GAIN * self.demand.clamp(0.0, 1.0))
            }
        }
    }
}

/// The faces to render: indices into `due`, by falling priority, while `faces` and `texels`
/// (what this frame has left of the budget) hold. Ties go to the lower index, so the pick is
/// deterministic. A face larger than the whole texel budget `whole` renders alone, when it
/// comes first and the frame has all of it: it would never render otherwise.
pub(super) fn pick(due: &[Due], faces: u32, texels: u64, whole: u64) -> Vec<usize> {
    let mut order: Vec<usize> = (0..due.len()).collect();
    order.sort_by(|&a, &b| due[b].priority().total_cmp(&due[a].priority()).then(a.cmp(&b)));
    let (mut left_faces, mut left_texels) = (faces, texels);
    let mut picked = Vec::new();
    for i in order {
        if left_faces == 0 {
            break;
        }
        if due[i].texels > left_texels {
            if picked.is_empty() && due[i].texels > whole && texels == whole {
                picked.push(i);
                break;
            }
            // A smaller face further down may still fit.
            continue;
        }
        left_faces -= 1;
        left_texels -= due[i].texels;
        picked.push(i);
    }
    picked
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Runs `frames` frames of `n` always-due faces with fixed demands; returns the largest age
    /// any face reached before rendering.
    fn simulate(demands: &[f32], budget: u32, frames: u32) -> u32 {
        let mut ages: Vec<Option<u32>> = vec![None; demands.len()];
        let mut worst = 0;
        for _ in 0..frames {
            let due: Vec<Due> = ages
                .iter()
                .zip(demands)
                .map(|(&age, &demand)| Due { age, period: 1, demand, texels: 1 })
                .collect();
            let picked = pick(&due, budget, u64::MAX, u64::MAX);
            assert!(picked.len() as u32 <= budget);
            for age in ages.iter_mut() {
                *age = age.map(|a| a + 1);
            }
            for i in picked {
                worst = worst.max(ages[i].unwrap_or(0));
                ages[i] = Some(0);
            }
            // A face that has not rendered yet counts as old as the run.
            worst = worst.max(ages.iter().map(|a| a.unwrap_or(0)).max().unwrap_or(0));
        }
        worst
    }

    #[test]
    fn equal_demands_are_a_round_robin() {
        assert_eq!(simulate(&[0.5; 42], 6, 300), 7);
        assert_eq!(simulate(&[1.0; 42], 8, 300), 6);
    }

    #[test]
    fn no_face_starves() {
        // A small deterministic generator: the demands of a scene where a few faces matter.
        let mut seed = 0x9e37_79b9_u32;
        let mut next = || {
            seed ^= seed << 13;
            seed ^= seed >> 17;
            seed ^= seed << 5;
            (seed % 1000) as f32 / 1000.0
        };
        for (n, budget) in [(42usize, 6u32), (42, 1), (384, 12), (12, 5)] {
            for _ in 0..5 {
                let demands: Vec<f32> = (0..n).map(|_| next().powi(4)).collect();
                let bound = ((1.0 + DEMAND_GAIN) * n as f32 / budget as f32).ceil() as u32 + 1;
                let worst = simulate(&demands, budget, 600);
                assert!(worst <= bound, "n {n}, budget {budget}: a face waited {worst} > {bound} frames");
            }
        }
    }

    #[test]
    fn demanded_faces_render_more_often() {
        let mut ages = [Some(0u32), Some(0)];
        let mut renders = [0; 2];
        for _ in 0..400 {
            for a in ages.iter_mut() {
                *a = a.map(|a| a + 1);
            }
            let due = [0.0, 1.0].map(|demand| Due { age: None, period: 1, demand, texels: 1 });
            let due: Vec<Due> = due.iter().zip(ages).map(|(d, age)| Due { age, ..*d }).collect();
            for i in pick(&due, 1, u64::MAX, u64::MAX) {
                renders[i] += 1;
                ages[i] = Some(0);
            }
        }
        // Priorities age·1 and age·4: the demanded face renders about 4 times as often.
        assert!(renders[1] >= 3 * renders[0], "{renders:?}");
        assert!(renders[0] > 0, "{renders:?}");
    }

    #[test]
    fn texels_are_a_second_limit() {
        let due = [4096u64, 16384, 1024].map(|texels| Due { age: Some(1), period: 1, demand: 0.0, texels });
        // 16384 does not fit in 10000 after 4096; 1024 still does.
        assert_eq!(pick(&due, 6, 10_000, 10_000), vec![0, 2]);
        assert_eq!(pick(&due, 1, u64::MAX, u64::MAX), vec![0]);
        assert!(pick(&due, 0, u64::MAX, u64::MAX).is_empty());
    }

    /// A face larger than the whole texel budget (a 2048² probe under the default 6 · 512²)
    /// renders alone when it comes first, and waits while others come before it: it neither
    /// starves nor shares a frame.
    #[test]
    fn a_face_larger_than_the_budget_renders_alone() {
        let big = Due { age: Some(5), period: 1, demand: 0.0, texels: 2048 * 2048 };
        let small = Due { age: Some(1), period: 1, demand: 0.0, texels: 64 * 64 };
        let budget = 6 * 512 * 512;
        assert_eq!(pick(&[small, big, small], 6, budget, budget), vec![1]);
        let older_small = Due { age: Some(9), ..small };
        assert_eq!(pick(&[older_small, big, small], 6, budget, budget), vec![0, 2]);
        let mut ages = [Some(0u32); 7];
        let mut big_renders = 0;
        for _ in 0..70 {
            for a in ages.iter_mut() {
                *a = a.map(|a| a + 1);
            }
            let due: Vec<Due> = ages
                .iter()
                .enumerate()
                .map(|(i, &age)| Due { age, ..if i == 0 { big } else { small } })
                .collect();
            for i in pick(&due, 6, budget, budget) {
                big_renders += (i == 0) as u32;
                ages[i] = Some(0);
            }
        }
        assert!(big_renders >= 10, "the big face rendered {big_renders} times in 70 frames");
    }
}
