//! Stage 4: robust PnP (`incusreg_pnp::solve_pnp`: RANSAC, EPnP + Levenberg–Marquardt, the
//! near-orthographic mirror pose) on the frame's correspondences.

use incusreg_pnp::{Intrinsics, PnpError, PnpOptions, PnpResult, solve_pnp};

use super::{Correspondences, EstimatorOptions, NotFound};
use crate::{Crop, InferError};

/// The PnP pose of `c`, or why there is none; an invalid camera is an error. The inlier
/// threshold is at least `threshold_crop_px` crop pixels in frame pixels (see
/// [`EstimatorOptions::threshold_crop_px`]).
pub(super) fn robust_pnp(
    options: &EstimatorOptions,
    c: &Correspondences,
    k: &Intrinsics,
    crop: &Crop,
) -> Result<Result<PnpResult, NotFound>, InferError> {
    let result = solve_pnp(
        &c.object,
        &c.image,
        k,
        &PnpOptions {
            threshold_px: options
                .pnp
                .threshold_px
                .max(options.threshold_crop_px * crop.side / crop.size as f64),
            ..options.pnp
        },
    );
    Ok(match result {
        Ok(r)
            if r.pose
                .rotation
                .matrix()
                .iter()
                .chain(r.pose.translation.iter())
                .all(|x| x.is_finite()) =>
        {
            Ok(r)
        }
        Ok(_) => Err(NotFound {
            reason: "PnP returned a non-finite pose".into(),
        }),
        Err(e @ PnpError::InvalidCamera(_)) => {
            return Err(InferError::InvalidInput(e.to_string()));
        }
        // "incus not found: PnP failed: no pose found: RANSAC found no pose…" said the same thing
        // three times and, after a long path, ran past one line: RANSAC's reason says it once.
        Err(PnpError::NoSolution(why)) => Err(NotFound { reason: why }),
        Err(e) => Err(NotFound {
            reason: format!("PnP failed: {e}"),
        }),
    })
}
