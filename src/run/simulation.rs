//! A sheet's state and its time integration: the stepper a scene asks for ([`Stepper`]: RK4,
//! the adaptive embedded pairs, the stiffly stable `imex`) and [`Simulation`] (positions, time,
//! step counters, the fixed step's checks: unstable step, node-speed growth). The right-hand side
//! itself is [`crate::model::system::System`].

// Index loops over the 3 coordinates read more clearly than iterator chains here.
#![allow(clippy::needless_range_loop)]

use crate::integrate::explicit::{Erk, FixedRk4, Rk4, Tableau};
use crate::integrate::rosenbrock::{Rosenbrock, SheetImex, SheetImplicit, ROS34PW2};
use crate::integrate::{StepInfo, Stepper as Integrator};
use crate::model::system::{SimError, System};
use crate::Vec3;

/// The time stepper a scene asks for: any [`crate::integrate::Stepper`] of the sheet's
/// [`System`], called through it (`Deref`).
pub struct Stepper(Box<dyn Integrator<System>>);

impl Stepper {
    /// A stepper of the sheet.
    pub fn new(s: impl Integrator<System> + 'static) -> Stepper {
        Stepper(Box::new(s))
    }

    /// `rk4` with the fixed step `dt` (`n` nodes).
    pub fn rk4(n: usize, dt: f64) -> Stepper {
        Stepper::new(FixedRk4 { rk: Rk4::new(n), dt })
    }

    /// An embedded pair (`bs32`, `dp54`) from the trial step `h_init`.
    pub fn embedded(tab: &'static Tableau, n: usize, h_init: f64, rtol: f64, atol: f64) -> Stepper {
        Stepper::new(Erk::new(tab, n, h_init, rtol, atol))
    }

    /// `imex`: ROS34PW2 with the sheet's implicit part (`m0` the preconditioner's self-mobility).
    pub fn imex(n: usize, h_init: f64, rtol: f64, atol: f64, m0: f64) -> Stepper {
        let ros = Rosenbrock::new(&ROS34PW2, n, h_init, rtol, atol);
        Stepper::new(SheetImex { ros, lin: SheetImplicit::new(n, m0) })
    }
}

impl std::ops::Deref for Stepper {
    type Target = dyn Integrator<System>;
    fn deref(&self) -> &Self::Target {
        &*self.0
    }
}

impl std::ops::DerefMut for Stepper {
    fn deref_mut(&mut self) -> &mut Self::Target {
        &mut *self.0
    }
}

/// A sheet's state and its integration: positions, time, step counters.
pub struct Simulation {
    pub sys: System,
    pub stepper: Stepper,
    pub x: Vec<Vec3>,
    pub t: f64,
    pub steps: u64,
    pub rejected: u64,
    /// Shortest rest edge, for the instability check of fixed steps.
    pub l_min: f64,
    prev: Vec<Vec3>,
    /// The node-speed growth check of fixed explicit steps.
    pub growth: GrowthCheck,
}

/// A fixed explicit step that is unstable for some mode lets that mode grow geometrically,
/// by a factor `|R(h lambda)| > 1` per step, while every physical rate here is O(1) in units of
/// the strain rate (the fastest physical growth, compressive buckling, is ~0.3 for the paper's
/// sheets). So the check watches the largest node speed `vmax` at the start of each step over
/// the last [`GrowthCheck::WINDOW`] steps: when it has grown by at least [`GrowthCheck::FACTOR`]
/// from the window's minimum (taken no smaller than a floor of 1% of the imposed flow's speed
/// at the sheet's initial radius, so round-off near a steady state cannot trigger it) at a rate
/// above [`GrowthCheck::RATE`] per unit time, the run stops. The unstable-step check (a step's
/// departure from its first-order prediction) misses a mode that grows from round-off over
/// many steps; this one does not (`validation/fine-mesh`: RK4 at 1e-4 on 100 rings, vmax 1 -> 29
/// by t = 0.002, a rate of ~1700).
#[derive(Clone, Debug, Default)]
pub struct GrowthCheck {
    hist: std::collections::VecDeque<(f64, f64)>,
    /// The speed floor (set from the initial state).
    pub floor: f64,
}

impl GrowthCheck {
    pub const WINDOW: usize = 64;
    pub const FACTOR: f64 = 4.0;
    pub const RATE: f64 = 100.0;

    /// Observe the node speeds `v` at the start of a step at time `t`.
    pub fn observe(&mut self, t: f64, v: &[Vec3]) -> Result<(), SimError> {
        let vmax = v.iter().map(|p| (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt()).fold(0.0, f64::max);
        if self.hist.len() == Self::WINDOW {
            self.hist.pop_front();
        }
        let (mut t_min, mut v_min) = (t, vmax.max(self.floor));
        for &(tt, vv) in &self.hist {
            if vv.max(self.floor) < v_min {
                t_min = tt;
                v_min = vv.max(self.floor);
            }
        }
        self.hist.push_back((t, vmax));
        if vmax >= Self::FACTOR * v_min && t > t_min {
            let rate = (vmax / v_min).ln() / (t - t_min);
            if rate > Self::RATE {
                return Err(SimError::Growth { from: v_min, to: vmax, t0: t_min, t1: t, rate });
            }
        }
        Ok(())
    }
}

impl Simulation {
    pub fn new(sys: System, stepper: Stepper, x: Vec<Vec3>, t: f64, l_min: f64) -> Simulation {
        let prev = x.clone();
        let mut growth = GrowthCheck::default();
        let r0 = x.iter().map(|p| (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt()).fold(0.0, f64::max);
        let mut v0 = [[0.0; 3]];
        sys.flow().add_velocity(&[[r0, r0, r0]], &mut v0);
        growth.floor = 0.01 * (v0[0][0].powi(2) + v0[0][1].powi(2) + v0[0][2].powi(2)).sqrt().max(r0 * 1e-3);
        Simulation { sys, stepper, x, t, steps: 0, rejected: 0, l_min, prev, growth }
    }

    /// Translate the sheet so that its node centroid is at the origin (see `flow.recenter`);
    /// returns the shift applied. The adaptive stepper's stored first stage is dropped.
    pub fn recenter(&mut self) -> Vec3 {
        let c = subtract_centroid(&mut self.x);
        if c != [0.0; 3] {
            self.stepper.invalidate();
        }
        c
    }

    /// Take one step of the stepper's own size, never shortened for output times (so the
    /// trajectory does not depend on them; outputs between steps come from
    /// [`crate::integrate::explicit::hermite`] interpolation). Returns the step taken. On error the state is unchanged.
    /// `rk4`'s step is checked for instability as in [`Simulation::advance_to`].
    pub fn step_once(&mut self) -> Result<f64, SimError> {
        let info = self.step_at_most(f64::INFINITY)?;
        self.t += info.h;
        Ok(info.h)
    }

    /// One step of at most `h_max` (counted; a fixed step checked: an unstable step and
    /// node-speed growth undo it and fail). The time is the caller's to advance.
    fn step_at_most(&mut self, h_max: f64) -> Result<StepInfo, SimError> {
        let fixed = self.stepper.fixed_start_velocity().is_some();
        if fixed {
            self.prev.copy_from_slice(&self.x);
        }
        let info = self.stepper.step(&mut self.sys, &mut self.x, h_max)?;
        if let Some(v) = self.stepper.fixed_start_velocity() {
            if let Err(e) = check_fixed_step(&self.x, &self.prev, v, info.h, self.l_min)
                .and_then(|_| self.growth.observe(self.t, v))
            {
                self.x.copy_from_slice(&self.prev);
                return Err(e);
            }
        }
        self.rejected += info.rejected as u64;
        self.steps += 1;
        Ok(info)
    }

    /// Translate the sheet so that its node centroid is at the origin, keeping an adaptive
    /// stepper's stored first stage valid (evaluated first if needed, then shifted by the
    /// imposed flow's velocity at the centroid: the flows are linear and the rest is
    /// translation invariant). Deterministic: a run resumed from a checkpoint written just
    /// before this call repeats it bit for bit. Returns the shift.
    pub fn recenter_keeping_stages(&mut self) -> Result<Vec3, SimError> {
        self.stepper.prime(&mut self.sys, &self.x)?;
        let c = subtract_centroid(&mut self.x);
        if c != [0.0; 3] {
            // an FSAL pair shifts its first stage; the implicit stepper evaluates f at the start
            // of every step itself, and forgets it
            let mut dv = [[0.0; 3]];
            self.sys.flow().add_velocity(&[c], &mut dv);
            self.stepper.translated(dv[0]);
        }
        Ok(c)
    }

    /// Step until `t == t_target` exactly (the last step is shortened to land on it; a fixed
    /// step within a relative `1e-6` of the remainder is stretched to it instead of leaving a
    /// sliver). On error the state is that of the last completed step.
    pub fn advance_to(&mut self, t_target: f64) -> Result<(), SimError> {
        while self.t < t_target {
            let remaining = t_target - self.t;
            let info = self.step_at_most(remaining)?;
            self.t = if info.h >= remaining { t_target } else { self.t + info.h };
        }
        Ok(())
    }
}

/// Subtract the node centroid from `x` (in place, when it is not exactly zero); returns it.
fn subtract_centroid(x: &mut [Vec3]) -> Vec3 {
    let n = x.len().max(1) as f64;
    let mut c = [0.0; 3];
    for p in x.iter() {
        for k in 0..3 {
            c[k] += p[k];
        }
    }
    for ck in c.iter_mut() {
        *ck /= n;
    }
    if c != [0.0; 3] {
        for p in x.iter_mut() {
            for k in 0..3 {
                p[k] -= c[k];
            }
        }
    }
    c
}

/// Instability check of a fixed step from `prev` (velocity `v` there) to `x`: a smooth solution
/// departs from its first-order prediction `x + h v(x)` by O(h^2); an unstable mode by O(the
/// whole displacement). Fast but smooth motion (a long stretched sheet, a drifting one) does
/// not trigger it. Fails when the departure exceeds a quarter of the shortest rest edge.
fn check_fixed_step(x: &[Vec3], prev: &[Vec3], v: &[Vec3], h: f64, l_min: f64) -> Result<(), SimError> {
    let mut dmax: f64 = 0.0;
    for ((a, b), v) in x.iter().zip(prev).zip(v) {
        let d =
            ((a[0] - b[0] - h * v[0]).powi(2) + (a[1] - b[1] - h * v[1]).powi(2) + (a[2] - b[2] - h * v[2]).powi(2))
                .sqrt();
        dmax = dmax.max(d);
    }
    if dmax > 0.25 * l_min {
        return Err(SimError::Unstable { dist: dmax, h, l_min });
    }
    Ok(())
}
