//! The LTVModels polish on the study's own data: on the NLD plant's training trajectory the
//! warm-started sweep over the tuning grid ends every λ with a certified optimum, including
//! λ = 1e-6, where the subgradients' partial sums are so large that their rounding alone
//! exceeds the certificate's 1e-9 tolerance (so it holds only with the rounding allowance).

use ltvkit::identify::tv::{self, TvParams, TvStatus};
use ltvkit_paper::config::Config;
use ltvkit_paper::experiment::{generate, Split};
use ltvkit_paper::plant::Scenario;

#[test]
fn nld_sweep_is_certified_at_every_lambda() {
    let config = Config::default();
    let train = generate(&config, Scenario::Nld, Split::Train)
        .unwrap()
        .take(1)
        .unwrap();
    let lambdas = config.tuning.tv().lambda.values();
    let fits = tv::sweep(&train, &lambdas, &TvParams::default());
    for (lambda, fit) in lambdas.iter().zip(&fits) {
        let status = fit.as_ref().unwrap().diagnostics.status;
        assert_eq!(status, TvStatus::Certified, "λ = {lambda:e}");
    }
}
