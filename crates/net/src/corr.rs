//! All-pairs correlation pyramid (RAFT / SEA-RAFT): the dot product of every LiDAR feature
//! with every camera feature at 1/8 resolution, divided by sqrt(C), average-pooled into
//! `levels` levels; each lookup samples a (2r+1)^2 window around the current match at every
//! level by bilinear interpolation with zero padding.
use tch::{Kind, Tensor};

#[derive(Debug)]
pub struct CorrPyramid {
    levels: Vec<Tensor>,
    radius: i64,
    batch: i64,
    height: i64,
    width: i64,
}

impl CorrPyramid {
    /// `f1` (LiDAR) and `f2` (camera): [B, C, H, W].
    pub fn new(f1: &Tensor, f2: &Tensor, levels: i64, radius: i64) -> Self {
        let [b, c, h, w] = f1.size()[..] else {
            panic!("features must be 4-D") // shapes are the model's own, not input
        };
        let a = f1.view([b, c, h * w]).transpose(1, 2);
        let corr = a.matmul(&f2.view([b, c, h * w])) / (c as f64).sqrt();
        let mut cur = corr.view([b * h * w, 1, h, w]);
        let mut out = vec![cur.shallow_clone()];
        for _ in 1..levels {
            cur = cur.avg_pool2d([2, 2], [2, 2], [0, 0], false, true, None::<i64>);
            out.push(cur.shallow_clone());
        }
        CorrPyramid {
            levels: out,
            radius,
            batch: b,
            height: h,
            width: w,
        }
    }

    /// Channels of a lookup: levels x (2r+1)^2.
    pub fn channels(levels: i64, radius: i64) -> i64 {
        levels * (2 * radius + 1) * (2 * radius + 1)
    }

    /// Samples the pyramid around `coords` [B, 2, H, W] (x, y at 1/8 resolution).
    pub fn lookup(&self, coords: &Tensor) -> Tensor {
        let (b, h, w, r) = (self.batch, self.height, self.width, self.radius);
        let opts = (Kind::Float, coords.device());
        let d = Tensor::arange_start(-r, r + 1, opts);
        // delta[i, j] = (dx = d[j], dy = d[i]).
        let dy = d.view([2 * r + 1, 1]).expand([2 * r + 1, 2 * r + 1], false);
        let dx = d.view([1, 2 * r + 1]).expand([2 * r + 1, 2 * r + 1], false);
        let delta = Tensor::stack(&[dx, dy], -1).view([1, 2 * r + 1, 2 * r + 1, 2]);
        let centre = coords.permute([0, 2, 3, 1]).reshape([b * h * w, 1, 1, 2]);
        let mut out = vec![];
        for (l, corr) in self.levels.iter().enumerate() {
            let s = corr.size();
            let (hl, wl) = (s[2], s[3]);
            let xy = &centre / (1i64 << l) as f64 + &delta;
            // Normalise to [-1, 1] with align_corners = true.
            let scale = Tensor::from_slice(&[
                2.0 / ((wl - 1).max(1) as f32),
                2.0 / ((hl - 1).max(1) as f32),
            ])
            .to_device(coords.device());
            let grid = xy * scale - 1.0;
            let sampled = corr.grid_sampler(&grid, 0, 0, true);
            out.push(sampled.view([b, h, w, -1]));
        }
        Tensor::cat(&out, -1).permute([0, 3, 1, 2]).contiguous()
    }
}
