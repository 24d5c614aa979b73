//! Running a scene: the set-up of a scene on its mesh, the time-stepping driver (output events,
//! stop rules, checkpoints, resume), the simulation state it advances, and the steady-state and
//! continuation problems (`lamina steady`, `lamina continue`).
//!
//! * [`setup`]: the one path from a scene to a sheet (mesh, checks, resolved rules, initial
//!   state with `init.from` and mesh sequencing, the `System`), for every command.
//! * [`driver`]: `run_scene`: the run's plan (step rules, resume), its loop (steps, output
//!   events, stop rules) and its recorder; with private parts: the output events and dense
//!   output (`events.rs`), the stop rules with their history (`stop.rs`) and the run folder's
//!   writer behind a small sink trait (`recorder.rs`).
//! * [`simulation`]: the stepper a scene asks for and the state with its step counters.
//! * [`steady`]: a scene turned into a Newton/continuation problem, and its run folder.
//! * [`steady_state`]: the steady state of a scene, with its stability, as a library call; the
//!   first state and options of a continuation.
//! * [`problem`]: the sheet as a `SteadyProblem` in a parameter.
//! * [`manifest`]: the typed manifest sections of `lamina steady`, `continue` and `continue
//!   --fold-curve` (the shared manifest type and its writer: [`crate::io::folder::Manifest`]).

pub mod driver;
mod error;
mod events;
pub mod manifest;
pub mod problem;
mod recorder;
pub mod setup;
pub mod simulation;
pub mod steady;
pub mod steady_state;
mod stop;
