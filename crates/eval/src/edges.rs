//! Edges from the learned models (paper §3.3): the task model jumps to an edge's end state in
//! one call; the action model is rolled out step by step under the policy's actions.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use belt_core::{BoxError, Edge, PlanRng, Propagator};
use belt_learn::dynamics::{ActionModel, DynamicsScratch, TaskModel};
use belt_learn::{Actor, Policy};
use belt_playground::layout::OBS_DIM;

use crate::planning::{LearnedEdges, ModelKind, PgState, PgTask};
use crate::{EvalError, Result};

/// Task-model edges: one prediction of the state `steps` steps later (end state only).
pub struct TaskModelPropagator {
    model: TaskModel,
    policy: Arc<Policy>,
    scratch: DynamicsScratch,
    out: Vec<f32>,
}

impl TaskModelPropagator {
    /// Edges of `policy`'s tasks predicted by `model`.
    pub fn new(model: TaskModel, policy: Arc<Policy>) -> Self {
        Self {
            model,
            policy,
            scratch: DynamicsScratch::default(),
            out: vec![0.0; OBS_DIM],
        }
    }
}

impl Propagator<PgState, PgTask> for TaskModelPropagator {
    fn propagate(
        &mut self,
        from: &PgState,
        task: &PgTask,
        steps: u32,
        _rng: &mut PlanRng,
    ) -> std::result::Result<Edge<PgState>, BoxError> {
        let z = self
            .policy
            .z_from_noise(&from.obs32, &task.goal, &task.noise)?;
        self.model.predict_with(
            &from.obs32,
            &task.goal,
            &z,
            steps,
            &mut self.scratch,
            &mut self.out,
        )?;
        Ok(Edge::end_only(PgState::from_f32(&self.out)?))
    }
}

/// Action-model edges: the policy acts on the model's predicted states, one step at a time
/// (full trajectories; the paper found these drift).
pub struct ActionModelPropagator {
    model: ActionModel,
    policy: Arc<Policy>,
    scratch: DynamicsScratch,
    actor: Actor,
}

impl ActionModelPropagator {
    /// Edges of `policy`'s actions predicted by `model`.
    pub fn new(model: ActionModel, policy: Arc<Policy>) -> Self {
        Self {
            model,
            policy,
            scratch: DynamicsScratch::default(),
            actor: Actor::new(),
        }
    }
}

impl Propagator<PgState, PgTask> for ActionModelPropagator {
    fn propagate(
        &mut self,
        from: &PgState,
        task: &PgTask,
        steps: u32,
        rng: &mut PlanRng,
    ) -> std::result::Result<Edge<PgState>, BoxError> {
        let z = self
            .policy
            .z_from_noise(&from.obs32, &task.goal, &task.noise)?;
        let mut x = from.obs32.to_vec();
        let mut next = vec![0f32; OBS_DIM];
        let mut action = vec![0f32; self.policy.action_dim()];
        let mut states = Vec::with_capacity(steps as usize);
        // Every edge starts a new rollout (chunk and history): a task's rollout begins at
        // its own start state.
        self.actor.restart();
        for _ in 0..steps {
            self.actor
                .act(&self.policy, &x, &task.goal, &z, rng, &mut action)?;
            self.model
                .predict_with(&x, &action, &mut self.scratch, &mut next)?;
            states.push(PgState::from_f32(&next)?);
            std::mem::swap(&mut x, &mut next);
        }
        Ok(Edge::trajectory(states))
    }
}

/// The learned models found on disk.
#[derive(Clone, Default)]
pub struct LearnedModels {
    /// The task model, if its folder exists.
    pub task: Option<TaskModel>,
    /// The action model, if its folder exists.
    pub action: Option<ActionModel>,
    /// The folders they were looked for in, for the error when a method needs a missing one.
    pub dirs: Option<(PathBuf, PathBuf)>,
}

impl LearnedModels {
    /// Loads each model whose folder exists for this playground (a folder that exists but
    /// does not load, or whose action model acts in other bounds, is an error; a missing one
    /// is reported when a method needs it).
    pub fn load_available(task_dir: &Path, action_dir: &Path) -> Result<Self> {
        Self::load_needed(task_dir, action_dir, true, true)
    }

    /// As [`Self::load_available`], but only the models a run uses (`task`, `action`): one it
    /// does not use is not read, so a broken or foreign folder there does not stop it.
    pub fn load_needed(
        task_dir: &Path,
        action_dir: &Path,
        task: bool,
        action: bool,
    ) -> Result<Self> {
        let task = (task && task_dir.is_dir())
            .then(|| TaskModel::load_for_layout(task_dir, &crate::layout::layout_info()))
            .transpose()?;
        let action = (action && action_dir.is_dir())
            .then(|| crate::layout::load_action_model(action_dir))
            .transpose()?;
        Ok(Self {
            task,
            action,
            dirs: Some((task_dir.to_path_buf(), action_dir.to_path_buf())),
        })
    }
}

impl LearnedEdges for LearnedModels {
    fn propagator(
        &self,
        kind: ModelKind,
        policy: Arc<Policy>,
    ) -> Result<Box<dyn Propagator<PgState, PgTask>>> {
        let missing = |what: &str, dir: Option<&PathBuf>, flag: &str| {
            EvalError::MissingModel(match dir {
                Some(dir) => format!(
                    "the {what} model is needed and its folder {} does not exist; give one \
                     with {flag} (the committed one is models/{what}-model; `make models` \
                     trains it)",
                    dir.display()
                ),
                None => format!("the {what} model is needed and none was loaded"),
            })
        };
        let dirs = self.dirs.as_ref();
        match kind {
            ModelKind::Task => {
                let m = self
                    .task
                    .clone()
                    .ok_or_else(|| missing("task", dirs.map(|d| &d.0), "--task-model"))?;
                Ok(Box::new(TaskModelPropagator::new(m, policy)))
            }
            ModelKind::Action => {
                let m = self
                    .action
                    .clone()
                    .ok_or_else(|| missing("action", dirs.map(|d| &d.1), "--action-model"))?;
                Ok(Box::new(ActionModelPropagator::new(m, policy)))
            }
            ModelKind::Sim => Err(EvalError::Parameter {
                name: "model",
                value: "sim".into(),
                accepted: "task or action (the simulator is not a learned model)",
            }),
        }
    }

    fn weights_hash(&self, kind: ModelKind) -> Option<String> {
        match kind {
            ModelKind::Task => self.task.as_ref().map(|m| m.config().weights_hash.clone()),
            ModelKind::Action => self
                .action
                .as_ref()
                .map(|m| m.config().weights_hash.clone()),
            ModelKind::Sim => None,
        }
    }
}
