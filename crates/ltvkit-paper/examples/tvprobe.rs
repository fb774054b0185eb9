use ltvkit::identify::tv::TvParams;
use ltvkit::identify::{Method, Params};
use ltvkit_paper::config::Config;
use ltvkit_paper::experiment::{generate, Split};
use ltvkit_paper::plant::Scenario;
use std::time::Instant;

fn main() {
    let config = Config::default();
    let nmax: usize = std::env::args()
        .nth(1)
        .map(|s| s.parse().unwrap())
        .unwrap_or(1000);
    let mut total = 0.0;
    if let (Some(si), Some(l)) = (std::env::args().nth(2), std::env::args().nth(3)) {
        let s = Scenario::ALL[si.parse::<usize>().unwrap()];
        let train = generate(&config, s, Split::Train).unwrap().take(1).unwrap();
        let l: f64 = l.parse().unwrap();
        let reps: usize = std::env::args()
            .nth(4)
            .map(|s| s.parse().unwrap())
            .unwrap_or(1);
        let t1 = Instant::now();
        for _ in 0..reps {
            let cold = TvParams {
                lambda: l,
                ..TvParams::default()
            }
            .check()
            .unwrap()
            .fit(&train)
            .unwrap();
            println!(
                "it={} fac={} {:?} f={:.9e}",
                cold.diagnostics.iterations,
                cold.diagnostics.factorizations,
                cold.diagnostics.status,
                cold.diagnostics.objective
            );
        }
        println!("{:.2} ms", t1.elapsed().as_secs_f64() * 1e3 / reps as f64);
        return;
    }
    let only: Option<usize> = std::env::var("ONLY").ok().map(|s| s.parse().unwrap());
    for (si, &s) in Scenario::ALL.iter().enumerate() {
        if only.is_some_and(|o| o != si) {
            continue;
        }
        let train = generate(&config, s, Split::Train).unwrap().take(1).unwrap();
        let train = if nmax < 1000 {
            ltvkit::data::Dataset::new(
                vec![truncate(&train.trajectories()[0], nmax)],
                train.dt(),
                0.0,
            )
            .unwrap()
        } else {
            train
        };
        let lambdas: Vec<f64> = (0..17).map(|i| 10f64.powf(-6.0 + 0.5 * i as f64)).collect();
        let t0 = Instant::now();
        let sweep = ltvkit::identify::tv::sweep(&train, &lambdas, &TvParams::default());
        let ts = t0.elapsed().as_secs_f64();
        total += ts;
        println!("{s:?}: sweep {:.3} s", ts);
        if std::env::var("SWEEP_ONLY").is_ok() {
            let it: usize = sweep
                .iter()
                .map(|r| r.as_ref().unwrap().diagnostics.iterations)
                .sum();
            let cert = sweep
                .iter()
                .filter(|r| {
                    r.as_ref().unwrap().diagnostics.status
                        == ltvkit::identify::tv::TvStatus::Certified
                })
                .count();
            println!("   iterations {it}, certified {cert}");
            continue;
        }
        for (l, r) in lambdas.iter().zip(&sweep) {
            let r = r.as_ref().unwrap();
            let t1 = Instant::now();
            let cold = TvParams {
                lambda: *l,
                ..TvParams::default()
            }
            .check()
            .unwrap()
            .fit(&train)
            .unwrap();
            let tc = t1.elapsed().as_secs_f64();
            let d = &r.diagnostics;
            println!(
                "  λ={l:.1e} warm it={} fac={} {:?} f={:.6e} | cold it={} fac={} {:?} {:.1} ms",
                d.iterations,
                d.factorizations,
                d.status,
                d.objective,
                cold.diagnostics.iterations,
                cold.diagnostics.factorizations,
                cold.diagnostics.status,
                tc * 1e3
            );
        }
    }
    println!("total sweep {total:.3} s");
}

fn truncate(t: &ltvkit::data::Trajectory, n: usize) -> ltvkit::data::Trajectory {
    let x = t.x().columns(0, n + 1).into_owned();
    let u = t.u().columns(0, n).into_owned();
    ltvkit::data::Trajectory::new(x, u).unwrap()
}
