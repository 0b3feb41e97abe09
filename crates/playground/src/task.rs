//! The 18 short-horizon tasks of the paper (appendix "Play Environment and Tasks") and the task
//! families its Table 2 breaks results down by.
//!
//! Names are stable snake_case identifiers: they appear in configs, datasets, logs and chain
//! files, so renaming one is a breaking change. [`Task::name`], [`std::fmt::Display`],
//! [`std::str::FromStr`] and serde all use the same spelling.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// One of the paper's 18 short-horizon manipulation tasks.
///
/// The order of the variants (and of [`Task::ALL`]) is the order of the paper's appendix list;
/// [`Task::index`] is the position in that order and `Ord` follows it, which makes chain
/// enumeration deterministic.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Task {
    /// Grasp the block out of the open drawer and place it on the desk surface.
    GraspLift,
    /// Grasp an upright block off the desk surface and lift it to a desired position.
    GraspUpright,
    /// Grasp a block lying flat on the desk surface and lift it to a desired position.
    GraspFlat,
    /// Open the sliding door: slide it from left to right.
    OpenSliding,
    /// Close the sliding door: slide it from right to left.
    CloseSliding,
    /// Open the closed desk drawer (the paper's "Drawer" task).
    OpenDrawer,
    /// Close the open desk drawer.
    CloseDrawer,
    /// Sweep the block from the desk into the open drawer.
    SweepObject,
    /// Knock an upright block over, so that it lies flat.
    KnockObject,
    /// Push the red button (its light is on only while it is pressed).
    PushRed,
    /// Push the green button (its light is on only while it is pressed).
    PushGreen,
    /// Push the blue button (its light is on only while it is pressed).
    PushBlue,
    /// Rotate a block lying flat on the desk 90 degrees counter-clockwise.
    RotateLeft,
    /// Rotate a block lying flat on the desk 90 degrees clockwise.
    RotateRight,
    /// Sweep a block lying flat on the desk a set distance to the left.
    SweepLeft,
    /// Sweep a block lying flat on the desk a set distance to the right.
    SweepRight,
    /// Place a block lying flat on the desk into the shelf.
    PutInShelf,
    /// Take the block out of the shelf and put it on the desk.
    PullOutOfShelf,
}

impl Task {
    /// Every task, in the paper's appendix order.
    pub const ALL: [Task; 18] = [
        Task::GraspLift,
        Task::GraspUpright,
        Task::GraspFlat,
        Task::OpenSliding,
        Task::CloseSliding,
        Task::OpenDrawer,
        Task::CloseDrawer,
        Task::SweepObject,
        Task::KnockObject,
        Task::PushRed,
        Task::PushGreen,
        Task::PushBlue,
        Task::RotateLeft,
        Task::RotateRight,
        Task::SweepLeft,
        Task::SweepRight,
        Task::PutInShelf,
        Task::PullOutOfShelf,
    ];

    /// The number of tasks (18).
    pub const COUNT: usize = Task::ALL.len();

    /// The stable snake_case name (also the serde and `Display` spelling).
    pub const fn name(self) -> &'static str {
        match self {
            Task::GraspLift => "grasp_lift",
            Task::GraspUpright => "grasp_upright",
            Task::GraspFlat => "grasp_flat",
            Task::OpenSliding => "open_sliding",
            Task::CloseSliding => "close_sliding",
            Task::OpenDrawer => "open_drawer",
            Task::CloseDrawer => "close_drawer",
            Task::SweepObject => "sweep_object",
            Task::KnockObject => "knock_object",
            Task::PushRed => "push_red",
            Task::PushGreen => "push_green",
            Task::PushBlue => "push_blue",
            Task::RotateLeft => "rotate_left",
            Task::RotateRight => "rotate_right",
            Task::SweepLeft => "sweep_left",
            Task::SweepRight => "sweep_right",
            Task::PutInShelf => "put_in_shelf",
            Task::PullOutOfShelf => "pull_out_of_shelf",
        }
    }

    /// The names of `tasks` joined by commas: how a chain is written on the command line
    /// (`--chain`), in plans and in results records.
    pub fn join_names(tasks: &[Task]) -> String {
        tasks.iter().map(|t| t.name()).collect::<Vec<_>>().join(",")
    }

    /// Position in [`Task::ALL`] (0..18), e.g. for one-hot encodings.
    pub const fn index(self) -> usize {
        self as usize
    }

    /// The paper's one-line description of the task (appendix, lightly edited).
    pub const fn description(self) -> &'static str {
        match self {
            Task::GraspLift => "grasp the block out of the open drawer and place it on the desk",
            Task::GraspUpright => "grasp an upright block off the desk and lift it",
            Task::GraspFlat => "grasp a block lying flat on the desk and lift it",
            Task::OpenSliding => "open the sliding door from left to right",
            Task::CloseSliding => "close the sliding door from right to left",
            Task::OpenDrawer => "open the closed desk drawer",
            Task::CloseDrawer => "close the open desk drawer",
            Task::SweepObject => "sweep the block from the desk into the open drawer",
            Task::KnockObject => "knock the upright block over",
            Task::PushRed => "push the red button",
            Task::PushGreen => "push the green button",
            Task::PushBlue => "push the blue button",
            Task::RotateLeft => "rotate the flat block 90 degrees counter-clockwise",
            Task::RotateRight => "rotate the flat block 90 degrees clockwise",
            Task::SweepLeft => "sweep the flat block a set distance to the left",
            Task::SweepRight => "sweep the flat block a set distance to the right",
            Task::PutInShelf => "place the flat block from the desk into the shelf",
            Task::PullOutOfShelf => "take the block out of the shelf and put it on the desk",
        }
    }

    /// The family this task is reported under in the paper's Table 2.
    pub const fn family(self) -> TaskFamily {
        match self {
            Task::GraspLift | Task::GraspUpright | Task::GraspFlat => TaskFamily::Grasp,
            Task::OpenSliding | Task::CloseSliding => TaskFamily::Slider,
            Task::OpenDrawer | Task::CloseDrawer => TaskFamily::Drawer,
            Task::SweepObject | Task::SweepLeft | Task::SweepRight => TaskFamily::Sweeping,
            Task::KnockObject => TaskFamily::Knock,
            Task::PushRed | Task::PushGreen | Task::PushBlue => TaskFamily::Button,
            Task::RotateLeft => TaskFamily::RotateLeft,
            Task::RotateRight => TaskFamily::RotateRight,
            Task::PutInShelf | Task::PullOutOfShelf => TaskFamily::Shelf,
        }
    }

    /// Whether the task leaves no lasting trace in the scene: a button's light is on only while
    /// the button is held down, so success can be judged only over the trajectory, never from a
    /// final state (the paper's "transient" tasks).
    pub const fn is_transient(self) -> bool {
        matches!(self, Task::PushRed | Task::PushGreen | Task::PushBlue)
    }
}

impl fmt::Display for Task {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A string that names no task.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[error("unknown task {name:?}; valid tasks are: {}", valid_task_names())]
pub struct UnknownTask {
    /// The string that was given.
    pub name: String,
}

fn valid_task_names() -> String {
    Task::ALL.map(Task::name).join(", ")
}

impl FromStr for Task {
    type Err = UnknownTask;

    /// Parses the exact snake_case name ([`Task::name`]).
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Task::ALL
            .into_iter()
            .find(|task| task.name() == s)
            .ok_or_else(|| UnknownTask { name: s.to_owned() })
    }
}

/// The task families of the paper's Table 2 ("Chain contains task ..."), one per row.
///
/// Table 2 reports rotate left and rotate right on separate rows (they behave very differently
/// under the task-model because of the angle wrap), so they are separate families here too.
/// "Sweeping" covers all three sweep tasks (into the drawer, left, right).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TaskFamily {
    /// "button, push any": push red / green / blue.
    Button,
    /// "drawer open/close".
    Drawer,
    /// "grasp": grasp lift / upright / flat.
    Grasp,
    /// "knock".
    Knock,
    /// "rotate left".
    RotateLeft,
    /// "rotate right".
    RotateRight,
    /// "shelf, in/out": put in shelf, pull out of shelf.
    Shelf,
    /// "slider, open/close": the sliding door.
    Slider,
    /// "sweeping": sweep object (into the drawer), sweep left, sweep right.
    Sweeping,
}

impl TaskFamily {
    /// Every family, in the order of Table 2's rows.
    pub const ALL: [TaskFamily; 9] = [
        TaskFamily::Button,
        TaskFamily::Drawer,
        TaskFamily::Grasp,
        TaskFamily::Knock,
        TaskFamily::RotateLeft,
        TaskFamily::RotateRight,
        TaskFamily::Shelf,
        TaskFamily::Slider,
        TaskFamily::Sweeping,
    ];

    /// The stable snake_case name (also the serde and `Display` spelling).
    pub const fn name(self) -> &'static str {
        match self {
            TaskFamily::Button => "button",
            TaskFamily::Drawer => "drawer",
            TaskFamily::Grasp => "grasp",
            TaskFamily::Knock => "knock",
            TaskFamily::RotateLeft => "rotate_left",
            TaskFamily::RotateRight => "rotate_right",
            TaskFamily::Shelf => "shelf",
            TaskFamily::Slider => "slider",
            TaskFamily::Sweeping => "sweeping",
        }
    }

    /// The row label the paper's Table 2 uses.
    pub const fn table_label(self) -> &'static str {
        match self {
            TaskFamily::Button => "button, push any",
            TaskFamily::Drawer => "drawer open/close",
            TaskFamily::Grasp => "grasp",
            TaskFamily::Knock => "knock",
            TaskFamily::RotateLeft => "rotate left",
            TaskFamily::RotateRight => "rotate right",
            TaskFamily::Shelf => "shelf, in/out",
            TaskFamily::Slider => "slider, open/close",
            TaskFamily::Sweeping => "sweeping",
        }
    }

    /// The tasks of this family, in [`Task::ALL`] order.
    pub fn tasks(self) -> Vec<Task> {
        Task::ALL
            .into_iter()
            .filter(|task| task.family() == self)
            .collect()
    }
}

impl fmt::Display for TaskFamily {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn all_has_18_distinct_tasks_in_index_order() {
        assert_eq!(Task::COUNT, 18);
        for (i, task) in Task::ALL.into_iter().enumerate() {
            assert_eq!(task.index(), i);
        }
        let mut names: Vec<_> = Task::ALL.map(Task::name).to_vec();
        names.sort_unstable();
        names.dedup();
        assert_eq!(names.len(), 18);
        assert!(Task::ALL.windows(2).all(|w| w[0] < w[1]), "Ord follows ALL");
    }

    #[test]
    fn from_str_roundtrips_every_name() {
        for task in Task::ALL {
            assert_eq!(task.name().parse::<Task>(), Ok(task));
            assert_eq!(task.to_string(), task.name());
        }
    }

    #[test]
    fn names_are_snake_case() {
        for task in Task::ALL {
            assert!(
                task.name()
                    .chars()
                    .all(|c| c.is_ascii_lowercase() || c == '_'),
                "{task}"
            );
        }
    }

    #[test]
    fn serde_uses_the_same_names() {
        for task in Task::ALL {
            let json = serde_json::to_string(&task).unwrap();
            assert_eq!(json, format!("\"{}\"", task.name()));
            assert_eq!(serde_json::from_str::<Task>(&json).unwrap(), task);
        }
        for family in TaskFamily::ALL {
            let json = serde_json::to_string(&family).unwrap();
            assert_eq!(json, format!("\"{}\"", family.name()));
            assert_eq!(serde_json::from_str::<TaskFamily>(&json).unwrap(), family);
        }
        assert!(serde_json::from_str::<Task>("\"sweep\"").is_err());
    }

    #[test]
    fn unknown_name_error_lists_every_valid_name() {
        let err = "sweep".parse::<Task>().unwrap_err();
        assert_eq!(err.name, "sweep");
        let msg = err.to_string();
        assert!(msg.contains("\"sweep\""), "{msg}");
        for task in Task::ALL {
            assert!(msg.contains(task.name()), "{msg} lacks {task}");
        }
        // Parsing is exact: no case folding, no surrounding whitespace.
        assert!("Push_Red".parse::<Task>().is_err());
        assert!(" push_red".parse::<Task>().is_err());
        assert!("".parse::<Task>().is_err());
    }

    #[test]
    fn families_partition_the_tasks() {
        let mut seen = Vec::new();
        for family in TaskFamily::ALL {
            let tasks = family.tasks();
            assert!(!tasks.is_empty(), "{family} is empty");
            seen.extend(tasks);
        }
        seen.sort();
        assert_eq!(seen, Task::ALL.to_vec());
        assert_eq!(
            TaskFamily::Button.tasks(),
            [Task::PushRed, Task::PushGreen, Task::PushBlue]
        );
        assert_eq!(
            TaskFamily::Sweeping.tasks(),
            [Task::SweepObject, Task::SweepLeft, Task::SweepRight]
        );
        assert_eq!(TaskFamily::RotateLeft.tasks(), [Task::RotateLeft]);
        assert_eq!(TaskFamily::Knock.tasks(), [Task::KnockObject]);
    }

    #[test]
    fn only_buttons_are_transient() {
        for task in Task::ALL {
            assert_eq!(task.is_transient(), task.family() == TaskFamily::Button);
        }
    }
}
