//! Candidate poses of one frame, for render-and-compare selection (`crate::select`).
//!
//! A correspondence-only pose of the small, nearly orthographic incus patch is fragile: smooth
//! (μ, ν) errors of 0.02 already flip it (issue 9). So instead of trusting one RANSAC answer the
//! frame gets several, each a different way the data could be explained:
//!
//! - the poses handed in (the pipeline's robust PnP);
//! - the best RANSAC models that disagree with each other (> `distinct_deg` apart), each refined
//!   on its own inliers;
//! - PnP on the correspondences of the predicted mask's confident core (probability ≥
//!   `core_probability`, `core_erosion` pixels inside the mask's edge), where the network is best;
//! - the viewing prior's mean rotation (at 12 rolls about the optical axis when roll is free),
//!   placed so that the rendered patch matches the predicted mask's centroid and area;
//! - the near-orthographic mirror partner of each of the above: `R′ = H R D`, H the reflection
//!   across the plane through the object's centroid perpendicular to its viewing ray, D the
//!   reflection across the object points' plane of least spread (so that det R′ = +1; for points on
//!   that plane `R′X = H R X`, the same image under weak perspective);
//! - in the slow mode, perturbations of the best one (`perturbations`).

use incusreg_pnp::{
    Intrinsics, LmOptions, PnpOptions, Pose, RobustLoss, epnp, refine_lm, solve_pnp,
};
use nalgebra::{Matrix3, Point2, Point3, Rotation3, SymmetricEigen, Vector2, Vector3};

use crate::InferError;
use crate::prior::{Side, ViewingPrior, rotation_angle};
use crate::score::{MappedScene, Scorer, centroid_and_radius};

/// 2D–3D correspondences of a frame (the pipeline's `Correspondences`, borrowed).
#[derive(Debug, Clone, Copy)]
pub struct CorrespondenceView<'a> {
    /// Continuous full-frame pixel coordinates.
    pub image: &'a [Point2<f64>],
    /// Points on the patient's mesh (mm, CT frame).
    pub object: &'a [Point3<f64>],
    /// Crop pixel index `j · S + i` each came from.
    pub pixel: &'a [u32],
}

/// What the hypotheses of a frame are made from (borrowed from the selection's inputs).
#[derive(Debug, Clone, Copy)]
pub struct HypothesisInputs<'a> {
    pub scene: &'a MappedScene,
    /// The frame camera.
    pub camera: &'a Intrinsics,
    pub correspondences: Option<CorrespondenceView<'a>>,
    /// Poses already found (e.g. the robust PnP result).
    pub candidates: &'a [Pose],
    pub prior: Option<&'a ViewingPrior>,
}

/// Where a hypothesis came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HypothesisSource {
    /// The `i`-th pose handed in.
    Candidate(usize),
    /// The `rank`-th best RANSAC model distinct from the better ones.
    RansacAlternative(usize),
    /// PnP on the confident core of the predicted mask.
    ConfidentCore,
    /// The viewing prior's mean rotation at the observed centroid and scale.
    Prior,
    /// The mirror partner of hypothesis `of`.
    Mirror { of: usize },
    /// A perturbation of hypothesis `of` (slow mode).
    Perturbed { of: usize },
}

impl HypothesisSource {
    /// A short name for reports.
    pub fn name(&self) -> String {
        match self {
            HypothesisSource::Candidate(i) => format!("candidate {i}"),
            HypothesisSource::RansacAlternative(r) => format!("ransac alternative {r}"),
            HypothesisSource::ConfidentCore => "confident core".into(),
            HypothesisSource::Prior => "prior".into(),
            HypothesisSource::Mirror { of } => format!("mirror of {of}"),
            HypothesisSource::Perturbed { of } => format!("perturbation of {of}"),
        }
    }
}

/// A candidate pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hypothesis {
    pub source: HypothesisSource,
    pub pose: Pose,
}

/// Settings of [`generate`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HypothesisOptions {
    /// RANSAC alternatives kept (0 disables them).
    pub ransac_models: usize,
    pub ransac_iterations: usize,
    /// Points on which each RANSAC model's inliers are counted (a fixed, spread subset).
    pub ransac_eval_points: usize,
    /// Inlier threshold (frame pixels).
    pub threshold_px: f64,
    /// Models closer than this (degrees) are the same model.
    pub distinct_deg: f64,
    pub core_probability: f32,
    pub core_erosion: usize,
    pub mirrors: bool,
    pub prior_pose: bool,
    /// Rolls of the prior's mean tried when its roll is free.
    pub prior_rolls: usize,
    /// Rotation of the slow mode's perturbations (degrees).
    pub perturbation_deg: f64,
    pub seed: u64,
}

impl Default for HypothesisOptions {
    fn default() -> Self {
        HypothesisOptions {
            ransac_models: 3,
            ransac_iterations: 150,
            ransac_eval_points: 256,
            threshold_px: 8.0,
            distinct_deg: 10.0,
            core_probability: 0.9,
            core_erosion: 2,
            mirrors: true,
            prior_pose: true,
            prior_rolls: 12,
            perturbation_deg: 12.0,
            seed: 0,
        }
    }
}

/// All hypotheses of a frame, near-duplicates (< 1° and < 0.2 mm at the region's centroid) removed.
pub(crate) fn generate(
    sc: &mut Scorer<'_>,
    inputs: &HypothesisInputs<'_>,
    opts: &HypothesisOptions,
) -> Result<Vec<Hypothesis>, InferError> {
    let mut out: Vec<Hypothesis> = inputs
        .candidates
        .iter()
        .enumerate()
        .map(|(i, p)| Hypothesis {
            source: HypothesisSource::Candidate(i),
            pose: *p,
        })
        .collect();
    if let Some(c) = inputs.correspondences {
        for (rank, pose) in ransac_alternatives(c.object, c.image, inputs.camera, opts)
            .into_iter()
            .enumerate()
        {
            out.push(Hypothesis {
                source: HypothesisSource::RansacAlternative(rank),
                pose,
            });
        }
        if let Some(pose) = confident_core_pose(&c, sc.obs, inputs.camera, opts) {
            out.push(Hypothesis {
                source: HypothesisSource::ConfidentCore,
                pose,
            });
        }
    }
    if opts.prior_pose
        && let Some(prior) = inputs.prior
    {
        let sides = match inputs.scene.side() {
            Some(s) => vec![s],
            None => vec![Side::Right, Side::Left],
        };
        // With roll free, the prior fixes only the axis: try the mean at `prior_rolls` rolls
        // about the camera's axis and let the images decide.
        let rolls = if prior.roll_spread_deg.is_some() {
            1
        } else {
            opts.prior_rolls.max(1)
        };
        for side in sides {
            let mean = prior.mean_for(side);
            for k in 0..rolls {
                let roll = Rotation3::from_axis_angle(
                    &Vector3::z_axis(),
                    std::f64::consts::TAU * k as f64 / rolls as f64,
                );
                if let Some(pose) = place_rotation(sc, &(roll * mean))? {
                    out.push(Hypothesis {
                        source: HypothesisSource::Prior,
                        pose,
                    });
                }
            }
        }
    }
    if opts.mirrors {
        let points: Vec<Vector3<f64>> = match inputs.correspondences {
            Some(c) if c.object.len() >= 4 => c.object.iter().map(|p| p.coords).collect(),
            _ => inputs.scene.region.clone(),
        };
        let n = out.len();
        for i in 0..n {
            let pose = mirror_pose(&out[i].pose, &points);
            out.push(Hypothesis {
                source: HypothesisSource::Mirror { of: i },
                pose,
            });
        }
    }
    let c = inputs.scene.region_centroid;
    let mut kept: Vec<Hypothesis> = Vec::with_capacity(out.len());
    for h in out {
        let finite = h
            .pose
            .rotation
            .matrix()
            .iter()
            .chain(h.pose.translation.iter())
            .all(|x| x.is_finite());
        let duplicate = kept.iter().any(|k| {
            rotation_angle(&k.pose.rotation, &h.pose.rotation).to_degrees() < 1.0
                && (k.pose.rotation * c + k.pose.translation
                    - h.pose.rotation * c
                    - h.pose.translation)
                    .norm()
                    < 0.2
        });
        if finite && h.pose.translation.z > 0.0 && !duplicate {
            kept.push(h);
        }
    }
    Ok(kept)
}

/// Principal axes (columns, descending variance) and centroid of a point set.
fn principal_axes(points: &[Vector3<f64>]) -> (Vector3<f64>, Matrix3<f64>, Vector3<f64>) {
    let n = points.len().max(1) as f64;
    let c = points.iter().sum::<Vector3<f64>>() / n;
    let mut cov = Matrix3::zeros();
    for p in points {
        let d = p - c;
        cov += d * d.transpose();
    }
    // Capped: nalgebra's `SymmetricEigen::new` iterates until it converges, on NaN never.
    let eig = SymmetricEigen::try_new(
        cov / n,
        f64::EPSILON,
        incusreg_pnp::MAX_DECOMPOSITION_ITERATIONS,
    )
    .unwrap_or(SymmetricEigen {
        eigenvectors: Matrix3::identity(),
        eigenvalues: Vector3::zeros(),
    });
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
    let axes = Matrix3::from_columns(&order.map(|k| eig.eigenvectors.column(k).into_owned()));
    let var = Vector3::new(
        eig.eigenvalues[order[0]],
        eig.eigenvalues[order[1]],
        eig.eigenvalues[order[2]],
    );
    (c, axes, var.map(|x| x.max(0.0)))
}

/// The near-orthographic mirror partner of `pose` for the object points `points` (module docs),
/// keeping the camera-frame position of their centroid.
pub fn mirror_pose(pose: &Pose, points: &[Vector3<f64>]) -> Pose {
    if points.is_empty() {
        return *pose;
    }
    let (c_obj, axes, _) = principal_axes(points);
    let n = axes.column(2).into_owned();
    let c_cam = pose.rotation * c_obj + pose.translation;
    let v = c_cam.normalize();
    let h = Matrix3::identity() - 2.0 * v * v.transpose();
    let d = Matrix3::identity() - 2.0 * n * n.transpose();
    // H R D is a rotation in exact arithmetic; re-orthonormalise against rounding.
    let Some(rotation) = incusreg_pnp::nearest_rotation(&(h * pose.rotation.matrix() * d)) else {
        return *pose;
    };
    Pose::new(rotation, c_cam - rotation * c_obj)
}

/// Rotations of `deg` about the camera's x and y axes through the object's centroid (the
/// directions a near-orthographic view constrains least), both signs.
pub fn perturbations(pose: &Pose, centroid_obj: &Vector3<f64>, deg: f64) -> Vec<Pose> {
    let c = pose.rotation * centroid_obj + pose.translation;
    let a = deg.to_radians();
    [Vector3::x(), -Vector3::x(), Vector3::y(), -Vector3::y()]
        .iter()
        .map(|axis| {
            let q = Rotation3::new(axis * a);
            Pose::new(q * pose.rotation, q * (pose.translation - c) + c)
        })
        .collect()
}

/// SplitMix64 (Steele et al., OOPSLA 2014): a seeded, dependency-free sample generator.
struct SplitMix(u64);

impl SplitMix {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }
}

/// The best RANSAC models (EPnP on 6-point samples, inliers counted on a fixed subset) that lie
/// more than `distinct_deg` from every better one, each refined by LM on its inliers.
pub fn ransac_alternatives(
    obj: &[Point3<f64>],
    img: &[Point2<f64>],
    k: &Intrinsics,
    opts: &HypothesisOptions,
) -> Vec<Pose> {
    let n = obj.len().min(img.len());
    if opts.ransac_models == 0 || n < 8 {
        return Vec::new();
    }
    let centroid = obj.iter().map(|p| p.coords).sum::<Vector3<f64>>() / n as f64;
    let obj_c: Vec<Vector3<f64>> = obj[..n].iter().map(|p| p.coords - centroid).collect();
    let img_n: Vec<Vector2<f64>> = img[..n]
        .iter()
        .map(|p| Vector2::new((p.x - k.cx) / k.fx, (p.y - k.cy) / k.fy))
        .collect();
    let stride = n.div_ceil(opts.ransac_eval_points.max(1));
    let eval: Vec<usize> = (0..n).step_by(stride.max(1)).collect();
    let thr2 = opts.threshold_px * opts.threshold_px;
    let inlier = |pose: &Pose, i: usize| {
        let c = pose.rotation * obj_c[i] + pose.translation;
        if c.z <= 0.0 {
            return false;
        }
        let du = k.fx * (c.x / c.z - img_n[i].x);
        let dv = k.fy * (c.y / c.z - img_n[i].y);
        du * du + dv * dv < thr2
    };
    let mut rng = SplitMix(opts.seed ^ 0x5eed_0fa1_7e00);
    let mut models: Vec<(usize, Pose)> = Vec::new();
    let mut sample = [0usize; 6];
    for _ in 0..opts.ransac_iterations {
        for s in 0..6 {
            loop {
                let i = rng.below(n);
                if !sample[..s].contains(&i) {
                    sample[s] = i;
                    break;
                }
            }
        }
        let so: Vec<Vector3<f64>> = sample.iter().map(|&i| obj_c[i]).collect();
        let si: Vec<Vector2<f64>> = sample.iter().map(|&i| img_n[i]).collect();
        let Ok(pose) = epnp(&so, &si, k.fx, k.fy) else {
            continue;
        };
        let count = eval.iter().filter(|&&i| inlier(&pose, i)).count();
        if count < 6 {
            continue;
        }
        let near = models.iter().position(|(_, m)| {
            rotation_angle(&m.rotation, &pose.rotation).to_degrees() < opts.distinct_deg
        });
        match near {
            Some(j) if models[j].0 < count => models[j] = (count, pose),
            Some(_) => {}
            None => models.push((count, pose)),
        }
        models.sort_by_key(|m| std::cmp::Reverse(m.0));
        models.truncate(opts.ransac_models);
    }
    let lm = LmOptions {
        loss: RobustLoss::Huber {
            scale_px: opts.threshold_px / 2.0,
        },
        max_iterations: 30,
        ..LmOptions::default()
    };
    models
        .into_iter()
        .map(|(_, pose)| {
            let idx: Vec<usize> = (0..n).filter(|&i| inlier(&pose, i)).collect();
            let o: Vec<Vector3<f64>> = idx.iter().map(|&i| obj_c[i]).collect();
            let m: Vec<Vector2<f64>> = idx.iter().map(|&i| img_n[i]).collect();
            let refined = refine_lm(&o, &m, k.fx, k.fy, &pose, &lm).map_or(pose, |r| r.pose);
            // Back from the centred object frame: X_cam = R (X − c̄) + t.
            Pose::new(
                refined.rotation,
                refined.translation - refined.rotation * centroid,
            )
        })
        .collect()
}

/// PnP on the correspondences of the confident core: probability ≥ `core_probability` and every
/// pixel within `core_erosion` (Chebyshev) visible.
fn confident_core_pose(
    c: &CorrespondenceView<'_>,
    obs: &crate::score::Observation,
    k: &Intrinsics,
    opts: &HypothesisOptions,
) -> Option<Pose> {
    let s = obs.size;
    let e = opts.core_erosion as isize;
    let core = |p: usize| {
        if obs.prob[p] < opts.core_probability {
            return false;
        }
        let (i, j) = ((p % s) as isize, (p / s) as isize);
        (-e..=e).all(|dj| {
            (-e..=e).all(|di| {
                let (x, y) = (i + di, j + dj);
                x >= 0
                    && y >= 0
                    && (x as usize) < s
                    && (y as usize) < s
                    && obs.visible[y as usize * s + x as usize]
            })
        })
    };
    let idx: Vec<usize> = (0..c.pixel.len().min(c.object.len()).min(c.image.len()))
        .filter(|&q| (c.pixel[q] as usize) < s * s && core(c.pixel[q] as usize))
        .collect();
    if idx.len() < 12 || idx.len() == c.pixel.len() {
        return None;
    }
    let obj: Vec<Point3<f64>> = idx.iter().map(|&q| c.object[q]).collect();
    let img: Vec<Point2<f64>> = idx.iter().map(|&q| c.image[q]).collect();
    solve_pnp(&obj, &img, k, &PnpOptions::default())
        .ok()
        .map(|r| r.pose)
}

/// Place `rotation` so that the rendered mapped region matches the predicted mask's centroid and
/// area: depth first from the region's projected RMS radius against the mask's, then three rounds
/// of render, shift the centroid, rescale the depth by √(rendered / predicted area).
fn place_rotation(
    sc: &mut Scorer<'_>,
    rotation: &Rotation3<f64>,
) -> Result<Option<Pose>, InferError> {
    let Some((c_obs, r_obs)) = sc.obs.centroid_and_radius() else {
        return Ok(None);
    };
    if r_obs <= 0.0 {
        return Ok(None);
    }
    let region = &sc.scene.region;
    let cen = sc.scene.region_centroid;
    let ms = region
        .iter()
        .map(|p| {
            let q = rotation * (p - cen);
            q.x * q.x + q.y * q.y
        })
        .sum::<f64>()
        / region.len() as f64;
    let kc = sc.camera;
    let mut target = c_obs;
    let mut z = kc.fx * ms.sqrt() / r_obs;
    let mut pose = Pose::identity();
    for _ in 0..4 {
        let ray = Vector3::new(
            (target[0] - kc.cx) / kc.fx,
            (target[1] - kc.cy) / kc.fy,
            1.0,
        );
        pose = Pose::new(*rotation, ray * z - rotation * cen);
        sc.render_view(&pose)?;
        let mask: Vec<bool> = {
            let mut m = vec![false; sc.obs.size * sc.obs.size];
            for px in &sc.mapped {
                m[px.index as usize] = true;
            }
            m
        };
        let Some((c_r, _)) = centroid_and_radius(&mask, sc.obs.size) else {
            break;
        };
        let ratio = (sc.mapped.len() as f64 / sc.obs.count as f64)
            .sqrt()
            .clamp(0.5, 2.0);
        z *= ratio;
        target = [target[0] + c_obs[0] - c_r[0], target[1] + c_obs[1] - c_r[1]];
    }
    Ok(Some(pose))
}
