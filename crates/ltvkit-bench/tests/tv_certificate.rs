//! The LTVModels polish on the study's own data: on the NLD plant's training trajectory the
//! warm-started sweep over the tuning grid ends every λ with a certified optimum, including
//! λ = 1e-6, where the subgradients' partial sums are so large that their rounding alone
//! exceeds the certificate's 1e-9 tolerance (so it holds only with the rounding allowance).
//! Over all five plants, the count of points the active set certifies from the previous
//! point's support without ADMM is the one the methods documentation gives.

use ltvkit::identify::tv::{self, TvDiagnostics, TvParams, TvStatus};
use ltvkit::identify::Fit;
use ltvkit_bench::config::Config;
use ltvkit_bench::experiment::{generate, Split};
use ltvkit_bench::plant::Scenario;

/// The study's LTVModels tuning sweep: its λ grid on the first training trajectory.
fn study_sweep(config: &Config, scenario: Scenario) -> Vec<ltvkit::Result<Fit<TvDiagnostics>>> {
    let train = generate(config, scenario, Split::Train)
        .unwrap()
        .take(1)
        .unwrap();
    tv::sweep(
        &train.view(),
        &config.tuning.tv().lambda.values(),
        &TvParams::default(),
    )
}

#[test]
fn nld_sweep_is_certified_at_every_lambda() {
    let config = Config::default();
    let lambdas = config.tuning.tv().lambda.values();
    let fits = study_sweep(&config, Scenario::Nld);
    for (lambda, fit) in lambdas.iter().zip(&fits) {
        let status = fit.as_ref().unwrap().diagnostics.status;
        assert_eq!(status, TvStatus::Certified, "λ = {lambda:e}");
    }
}

#[test]
fn study_sweeps_certify_62_of_85_points_without_admm() {
    let config = Config::default();
    let (mut points, mut without_admm) = (0, 0);
    for scenario in Scenario::ALL {
        for fit in study_sweep(&config, scenario) {
            let d = fit.unwrap().diagnostics;
            points += 1;
            if d.iterations == 0 {
                assert_eq!(d.status, TvStatus::Certified, "{scenario:?}");
                without_admm += 1;
            }
        }
    }
    assert_eq!((without_admm, points), (62, 85));
}
