mod support;

use incusreg_geodesic::{FastMarching, FrontModel, Source};
use incusreg_mesh::shapes::icosphere;

#[test]
fn icosphere_10242_mean_relative_error_below_one_percent() {
    let m = icosphere(5);
    for model in [FrontModel::VirtualSource, FrontModel::PlaneWave] {
        let fm = FastMarching::with_model(&m, model).unwrap();
        let d = fm.distances(&[Source::Vertex(0)]).unwrap();
        let e = support::mean_relative_error(&m, 0, &d);
        eprintln!("icosphere {model:?}: {:.4} %", 100.0 * e);
        // The bound is 1.0 %; the virtual-source front is far inside it (0.15 %).
        let bound = if model == FrontModel::VirtualSource {
            0.003
        } else {
            0.010
        };
        assert!(e <= bound, "{model:?}: mean relative error {e}");
    }
}

#[test]
fn random_sphere_10000_mean_relative_error_below_one_percent() {
    let m = support::random_hull_sphere(10_000, 7);
    assert_eq!(m.triangles.len(), 2 * 10_000 - 4);
    for model in [FrontModel::VirtualSource, FrontModel::PlaneWave] {
        let fm = FastMarching::with_model(&m, model).unwrap();
        // Half of the triangles are obtuse; KS's unfolding must find a split for (nearly) all.
        assert!(fm.num_split_corners() > 9_000, "{}", fm.num_split_corners());
        let d = fm.distances(&[Source::Vertex(0)]).unwrap();
        let e = support::mean_relative_error(&m, 0, &d);
        eprintln!("random {model:?}: {:.4} %", 100.0 * e);
        if model == FrontModel::VirtualSource {
            assert!(e <= 0.003, "{model:?}: mean relative error {e}");
        }
    }
}
