//! Named access to a system's state vector `y = [q (6n), q̇ (6n), W]`: [`State`] (owned) and
//! [`StateView`] (borrowed) get and set `X, Y, Z, φx, φy, θ` and their rates of a [`BodyId`]
//! instead of index arithmetic.
//!
//! ```
//! use freerotor::model::state::Coord;
//! use freerotor::reference::twin::TABLE2;
//!
//! let sys = TABLE2[0].system();
//! let rotor = sys.body_id("body1").unwrap();
//! let mut y = sys.initial_state();
//! y.set(rotor, Coord::PhiY, 0.12).set(rotor, Coord::ThetaDot, 1000.0);
//! assert_eq!(y.get(rotor, Coord::ThetaDot), 1000.0);
//! assert_eq!(y.as_slice()[sys.n_dof() + 5], 1000.0);
//! ```

use crate::model::body::BodyId;
use crate::model::system::System;

/// One coordinate of a body, or its rate: the twelve entries of a body in the state vector.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Coord {
    /// Centre of mass along the inertial X axis, m.
    X,
    /// Centre of mass along Y, m.
    Y,
    /// Centre of mass along Z (the spin axis), m.
    Z,
    /// First rotation, about X, rad.
    PhiX,
    /// Second rotation, about the once-rotated y axis, rad.
    PhiY,
    /// Spin angle, rad.
    Theta,
    /// Ẋ, m/s.
    XDot,
    /// Ẏ, m/s.
    YDot,
    /// Ż, m/s.
    ZDot,
    /// φ̇x, rad/s.
    PhiXDot,
    /// φ̇y, rad/s.
    PhiYDot,
    /// θ̇ (the spin speed), rad/s.
    ThetaDot,
}

impl Coord {
    /// The six coordinates, in state order (names in [`crate::model::body::COORD_NAMES`]).
    pub const POSITIONS: [Coord; 6] = [
        Coord::X,
        Coord::Y,
        Coord::Z,
        Coord::PhiX,
        Coord::PhiY,
        Coord::Theta,
    ];

    /// The rate of a coordinate (a rate is its own rate).
    pub fn rate(self) -> Coord {
        match self {
            Coord::X => Coord::XDot,
            Coord::Y => Coord::YDot,
            Coord::Z => Coord::ZDot,
            Coord::PhiX => Coord::PhiXDot,
            Coord::PhiY => Coord::PhiYDot,
            Coord::Theta => Coord::ThetaDot,
            rate => rate,
        }
    }

    /// `(k, is_rate)`: the coordinate's position `0..6` within a body and whether it is a rate.
    pub fn split(self) -> (usize, bool) {
        let i = self as usize;
        (i % 6, i >= 6)
    }
}

impl System {
    /// Position of `coord` of `body` in the state vector: `6 i + k` for a coordinate, `n_dof +
    /// 6 i + k` for a rate.
    pub fn state_index(&self, body: BodyId, coord: Coord) -> usize {
        let (k, rate) = coord.split();
        let base = if rate { self.n_dof() } else { 0 };
        base + 6 * body.index() + k
    }

    /// The state of rest at the origin (all coordinates, rates and the dissipated work zero),
    /// to set with [`State::set`].
    pub fn initial_state(&self) -> State {
        State {
            y: vec![0.0; self.state_len()],
            n_bodies: self.n_bodies(),
        }
    }
}

/// A state vector with named access; [`State::into_vec`] gives the plain vector the integrators
/// and linear models take.
#[derive(Clone, Debug, PartialEq)]
pub struct State {
    y: Vec<f64>,
    n_bodies: usize,
}

/// Position of `coord` of body `i` among `n` bodies; panics on a body beyond `n`.
fn index(n: usize, body: BodyId, coord: Coord) -> usize {
    assert!(
        body.index() < n,
        "{body} is not a body of this system ({n} bodies)"
    );
    let (k, rate) = coord.split();
    if rate {
        6 * n + 6 * body.index() + k
    } else {
        6 * body.index() + k
    }
}

impl State {
    /// A state of `sys` from its vector `y`; `None` unless `y.len() == sys.state_len()`.
    pub fn from_vec(sys: &System, y: Vec<f64>) -> Option<Self> {
        (y.len() == sys.state_len()).then_some(Self {
            y,
            n_bodies: sys.n_bodies(),
        })
    }

    /// The value of `coord` of `body`. Panics if `body` is not a body of the system.
    pub fn get(&self, body: BodyId, coord: Coord) -> f64 {
        self.y[index(self.n_bodies, body, coord)]
    }

    /// Sets `coord` of `body` to `value` (SI units: m, rad, m/s, rad/s). Panics if `body` is not
    /// a body of the system.
    pub fn set(&mut self, body: BodyId, coord: Coord, value: f64) -> &mut Self {
        self.y[index(self.n_bodies, body, coord)] = value;
        self
    }

    /// Work dissipated by the dampers since the start, J (the last entry).
    pub fn dissipated_work_j(&self) -> f64 {
        self.y[12 * self.n_bodies]
    }

    /// The state vector.
    pub fn as_slice(&self) -> &[f64] {
        &self.y
    }

    /// The state vector, mutable.
    pub fn as_mut_slice(&mut self) -> &mut [f64] {
        &mut self.y
    }

    /// The state vector, owned.
    pub fn into_vec(self) -> Vec<f64> {
        self.y
    }

    /// A borrowed view of this state.
    pub fn view(&self) -> StateView<'_> {
        StateView {
            y: &self.y,
            n_bodies: self.n_bodies,
        }
    }
}

impl From<State> for Vec<f64> {
    fn from(s: State) -> Self {
        s.y
    }
}

/// Named read access to a state vector held elsewhere (a sample of a trajectory).
#[derive(Clone, Copy, Debug)]
pub struct StateView<'a> {
    y: &'a [f64],
    n_bodies: usize,
}

impl<'a> StateView<'a> {
    /// A view of `y` as a state of `sys`; `None` unless `y.len() == sys.state_len()`.
    pub fn new(sys: &System, y: &'a [f64]) -> Option<Self> {
        (y.len() == sys.state_len()).then_some(Self {
            y,
            n_bodies: sys.n_bodies(),
        })
    }

    /// The value of `coord` of `body`. Panics if `body` is not a body of the system.
    pub fn get(&self, body: BodyId, coord: Coord) -> f64 {
        self.y[index(self.n_bodies, body, coord)]
    }

    /// Work dissipated by the dampers since the start, J.
    pub fn dissipated_work_j(&self) -> f64 {
        self.y[12 * self.n_bodies]
    }
}
