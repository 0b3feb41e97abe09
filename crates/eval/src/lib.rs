//! `belt-eval`: what needs both the environment and the networks (the layers: docs/architecture.md).
//!
//! - [`baselines`]: CEM in task space, single-goal LMP and the Chain-LMP oracle.
//! - [`corrective`]: corrective play, the scripted skills taking over from the policy's own
//!   states (DAgger-style data for the policy).
//! - [`edges`]: task-model and action-model propagators.
//! - [`evaluate`]: the Chain-4 evaluation: methods, resumable JSONL records, shards.
//! - [`layout`]: the playground's layout and action bounds as `belt-learn` sees them.
//! - [`play`]: recording play data (the playground's play generator into `belt-learn`'s
//!   Parquet writer).
//! - [`goal_reaching`]: the Learning-from-Play 18-task goal-reaching benchmark of a policy.
//! - [`model_checks`]: held-out checks of the task and action models.
//! - [`oracle`]: the oracle temporal distance from the task detectors (a diagnostic).
//! - [`report`]: Table 1, Table 2 and the bias figure from evaluation records.
//! - [`resume`]: resumable data jobs (play, D_π and corrective play).
//! - `run_lock`: one job at a time on one results file or check folder (a lock file).
//! - [`rollouts`]: D_π, policy rollouts towards play goals ([`rollouts::collect_rollouts`]).
//! - [`planning`]: BELT on the playground: node states, tasks, goal samples, the simulator
//!   propagator, [`planning::plan_chain`] and [`planning::execute`].
#![warn(missing_docs)]

pub mod baselines;
pub mod corrective;
pub mod edges;
pub mod evaluate;
pub mod goal_reaching;
pub mod layout;
pub mod model_checks;
pub mod oracle;
pub mod planning;
pub mod play;
pub mod report;
pub mod resume;
pub mod rollouts;

mod error;
mod run_lock;
pub use error::{EvalError, Result, read_input, read_input_bytes};

use belt_learn::{Actor, Policy};
use belt_playground::{Action, Observation, Playground, PlaygroundError};
use rand::Rng;

/// The policy driving MuJoCo one control step at a time: every rollout of belt-eval (the
/// benchmark, corrective play's prefix, D_π, BELT's simulator edges and executions) steps
/// through one, so they convert and apply actions and meet instability the same way.
pub(crate) struct PolicyStepper {
    actor: Actor,
    /// The action of the last step.
    pub(crate) action: Vec<f32>,
    a64: Vec<f64>,
}

impl PolicyStepper {
    pub(crate) fn new(policy: &Policy, actor: Actor) -> Self {
        let a = policy.action_dim();
        Self {
            actor,
            action: vec![0.0; a],
            a64: vec![0.0; a],
        }
    }

    /// Drops the rest of the actor's chunk (the goal or the latent changed).
    pub(crate) fn reset(&mut self) {
        self.actor.reset();
    }

    /// One step from `obs` towards `goal` with latent `z`: the new observation, or `None`
    /// when the step made the simulation unstable (the rollout ends there).
    pub(crate) fn step(
        &mut self,
        env: &mut Playground,
        policy: &Policy,
        obs: &[f32],
        goal: &[f32],
        z: &[f32],
        rng: &mut impl Rng,
    ) -> Result<Option<Observation>> {
        self.actor
            .act(policy, obs, goal, z, rng, &mut self.action)?;
        for (d, &v) in self.a64.iter_mut().zip(&self.action) {
            *d = f64::from(v);
        }
        match env.step(&Action::from_slice(&self.a64)?) {
            Ok(o) => Ok(Some(o)),
            Err(PlaygroundError::Unstable { .. }) => Ok(None),
            Err(e) => Err(e.into()),
        }
    }
}
