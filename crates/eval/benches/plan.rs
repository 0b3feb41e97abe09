//! BELT on the playground with the committed models (`models/`): one plan of the paper's
//! example chain with 2,500 samples and the task model (the project's target: ≤ 0.5 s), the same with the
//! action model, and a 250-sample simulator plan (MuJoCo + policy per step; a 2,500-sample plan
//! is not benched: ten times this one's time is an estimate, not a measurement); and the task-model plan with the options that are not in the
//! paper (progress-first selection, 100 aim draws, composed tasks).

use std::path::PathBuf;
use std::sync::Arc;

use belt_core::{PlannerConfig, SelectorKind};
use belt_eval::edges::LearnedModels;
use belt_eval::layout::{layout_info, load_policy};
use belt_eval::planning::{ChainProblem, GoalBank, ModelKind, Models, PlanSettings, plan_chain};
use belt_learn::Tdc;
use belt_playground::task::Task;
use criterion::{Criterion, criterion_group, criterion_main};

fn models() -> Models {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../models");
    let layout = layout_info();
    let learned = LearnedModels::load_available(&dir.join("task-model"), &dir.join("action-model"))
        .expect("learned models");
    Models {
        policy: Arc::new(load_policy(&dir.join("policy-gcbc")).expect("policy")),
        tdc: Some(Arc::new(
            Tdc::load_for_layout(dir.join("tdc"), &layout).expect("tdc"),
        )),
        goals: Arc::new(GoalBank::load(&dir.join("goals.json")).expect("goals")),
        learned: Some(Arc::new(learned)),
    }
}

fn bench(c: &mut Criterion) {
    let m = models();
    let chain = vec![
        Task::OpenDrawer,
        Task::PushRed,
        Task::CloseDrawer,
        Task::RotateLeft,
    ];
    let problem = ChainProblem::new(chain, 2).expect("chain");
    let mut g = c.benchmark_group("belt_plan");
    g.sample_size(10);
    for (name, model, samples, aimed) in [
        ("task_model_2500", ModelKind::Task, 2500, false),
        ("action_model_2500", ModelKind::Action, 2500, false),
        ("simulator_250", ModelKind::Sim, 250, false),
        (
            "task_model_2500_progress_aim100_compose",
            ModelKind::Task,
            2500,
            true,
        ),
    ] {
        let settings = PlanSettings {
            model,
            selector: SelectorKind::Tdc { d_cutoff: 64.0 },
            compose: aimed,
            shortcut: false,
            planner: PlannerConfig {
                samples,
                progress_first: aimed,
                aim_draws: if aimed { 100 } else { 1 },
                ..PlannerConfig::default()
            },
            seed: 0,
        };
        g.bench_function(name, |b| {
            b.iter(|| plan_chain(&problem, &m, &settings).expect("plan"))
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
