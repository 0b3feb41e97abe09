//! The recipe of docs/extending.md ("Learned components for your environment") done end to
//! end for an environment that is not the playground: `belt_learn::pads`, the guide's robot
//! lighting three pads in order. Its play is recorded with `PlayWriter` under a layout of its
//! own; a GCBC is trained on it; D_π is collected with that policy in the robot's simulator
//! and written with `RolloutWriter`; the TDC is trained on play and D_π, the task model on
//! D_π. BELT then plans with the learned TDC's cutoff rule and the learned policy as its local
//! policy, through the simulator and through the task model, and every plan found is executed
//! nine times by the policy and judged by the detector.

use belt_learn::pads::{self, LabConfig};

#[test]
fn belt_plans_with_networks_learned_on_another_environment() {
    let t0 = std::time::Instant::now();
    let tmp = tempfile::tempdir().unwrap();
    let cfg = LabConfig::default();
    let report = pads::run(&cfg, tmp.path()).unwrap();
    eprintln!(
        "D_π: {:.1}% of the rollouts head for a goal with more pads lit, {:.1}% light one",
        100.0 * report.d_pi_asked,
        100.0 * report.d_pi_lit
    );
    eprintln!(
        "held-out TDC: accuracy {:.3}, within one bin {:.3}",
        report.tdc_accuracy, report.tdc_within_one
    );
    let rows = [
        ("sim, tdc64", report.sim_tdc),
        ("sim, uniform", report.sim_uniform),
        ("task model, tdc64", report.task_tdc),
        ("task model, uniform", report.task_uniform),
    ];
    for (name, row) in rows {
        eprintln!(
            "{name}: {} of {} plans found, {} of their {} executions succeed",
            row.found, cfg.seeds, row.successes, row.executions
        );
        assert_eq!(row.executions, row.found * cfg.replays);
    }
    eprintln!("whole test {:?}", t0.elapsed());
    // Chance is 0.1.
    assert!(report.tdc_accuracy > 0.2, "{report:?}");
    // Through the simulator, the learned cutoff rule finds plans, and most of their
    // executions succeed; uniform selection finds fewer.
    let sim = report.sim_tdc;
    assert!(sim.found >= 6, "{report:?}");
    assert!(2 * sim.successes > sim.executions, "{report:?}");
    assert!(report.sim_uniform.found < sim.found, "{report:?}");
    // The task model's plans are found (asserted) but, as on the playground, seldom replay
    // (printed, not asserted): the planner pairs nodes with goals that have more pads lit
    // from places where D_π rarely starts such a rollout, and the model predicts the goal's
    // lights there.
    assert!(report.task_tdc.found >= 1, "{report:?}");
}
