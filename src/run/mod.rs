//! Running a scene: the time-stepping driver (output events, stop rules, checkpoints, resume),
//! the simulation state it advances, and the set-up of the steady-state and continuation
//! problems (`lamina steady`, `lamina continue`).
//!
//! * [`driver`]: `run_scene`: output rows and frames interpolated between steps, the stop rules
//!   (steady, unbounded, t_max, failed), interruption, resume.
//! * [`simulation`]: the stepper a scene asks for and the state with its step counters.
//! * [`steady`]: a scene turned into a Newton/continuation problem, and its run folder.

pub mod driver;
pub mod problem;
pub mod setup;
pub mod simulation;
pub mod steady;
pub mod steady_state;
