//! A generic, seeded RANSAC split into estimator, consensus and sampler (kornia-rs style), with
//! adaptive termination: the iteration count shrinks as the best inlier ratio grows.
use unicalib_core::hash::Rng;

/// Fits models to a minimal sample.
pub trait Estimator<D> {
    type Model: Clone;
    /// Size of a minimal sample.
    fn min_samples(&self) -> usize;
    /// Zero or more candidate models from the sample (P3P has up to four).
    fn fit(&self, data: &[D], sample: &[usize]) -> Vec<Self::Model>;
}

/// Scores a model on all data; lower cost is better. Writes the inlier indices. Costs only
/// grow as data is added, so scoring may stop (returning a cost >= `bound`) as soon as the
/// model cannot beat `bound`, the best cost so far: most minimal-sample models are wrong and
/// are dropped after a fraction of the data.
pub trait Consensus<D, M> {
    fn score(&self, model: &M, data: &[D], inliers: &mut Vec<usize>, bound: f64) -> f64;
}

/// MSAC's cost of one model: each datum within `threshold` is an inlier (written to
/// `inliers`) and costs its squared error (`error2`), any other the squared threshold;
/// stops as soon as the cost reaches `bound`. What a [`Consensus`] over a squared error is.
pub fn msac_score<D>(
    data: &[D],
    threshold: f64,
    inliers: &mut Vec<usize>,
    bound: f64,
    error2: impl Fn(&D) -> f64,
) -> f64 {
    let t2 = threshold * threshold;
    inliers.clear();
    let mut cost = 0.0;
    for (i, d) in data.iter().enumerate() {
        let e = error2(d);
        if e < t2 {
            inliers.push(i);
            cost += e;
        } else {
            cost += t2;
        }
        if cost >= bound {
            return cost;
        }
    }
    cost
}

/// Draws distinct sample indices.
pub trait Sampler {
    fn sample(&mut self, n: usize, k: usize, out: &mut Vec<usize>);
}

/// Uniform sampling without replacement from a seeded counter-based generator.
pub struct UniformSampler {
    rng: Rng,
}

impl UniformSampler {
    pub fn new(seed: u64) -> Self {
        UniformSampler {
            rng: Rng::for_index(seed, 0x5A3D, 0),
        }
    }
}

impl Sampler for UniformSampler {
    fn sample(&mut self, n: usize, k: usize, out: &mut Vec<usize>) {
        out.clear();
        while out.len() < k.min(n) {
            let i = self.rng.below(n as u64) as usize;
            if !out.contains(&i) {
                out.push(i);
            }
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RansacParams {
    pub max_iterations: usize,
    /// Probability that at least one all-inlier sample was drawn, for adaptive termination.
    pub confidence: f64,
}

/// The best model found, its inliers and the iterations used.
pub struct RansacResult<M> {
    pub model: M,
    pub inliers: Vec<usize>,
    pub iterations: usize,
}

pub fn ransac<D, E, C, S>(
    data: &[D],
    est: &E,
    cons: &C,
    sampler: &mut S,
    p: &RansacParams,
) -> Option<RansacResult<E::Model>>
where
    E: Estimator<D>,
    C: Consensus<D, E::Model>,
    S: Sampler,
{
    let k = est.min_samples();
    if data.len() < k {
        return None;
    }
    let mut best: Option<(f64, E::Model, Vec<usize>)> = None;
    let mut sample = Vec::with_capacity(k);
    let mut inliers = Vec::with_capacity(data.len());
    let mut needed = p.max_iterations;
    let mut it = 0;
    while it < needed.min(p.max_iterations) {
        it += 1;
        sampler.sample(data.len(), k, &mut sample);
        for model in est.fit(data, &sample) {
            let bound = best.as_ref().map_or(f64::INFINITY, |b| b.0);
            let cost = cons.score(&model, data, &mut inliers, bound);
            if best.as_ref().is_none_or(|b| cost < b.0) {
                let ratio = inliers.len() as f64 / data.len() as f64;
                best = Some((cost, model, inliers.clone()));
                // Iterations for `confidence` of one all-inlier sample at this inlier ratio.
                let all_in = ratio.powi(k as i32);
                needed = if all_in >= 1.0 - 1e-12 {
                    it
                } else if all_in <= 0.0 {
                    p.max_iterations
                } else {
                    ((1.0 - p.confidence).ln() / (1.0 - all_in).ln()).ceil() as usize
                };
            }
        }
    }
    best.map(|(_, model, inliers)| RansacResult {
        model,
        inliers,
        iterations: it,
    })
}
