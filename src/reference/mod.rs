//! The paper's reference systems: the fixed rotor of section 2, the Table 2 twin-body rotors
//! (Figure 3 layout), free chains of Figure-3 joints, equations (1) and (A10) as printed, and
//! eqs. (16)–(24) as printed and corrected; a system run in time in any of the models side by
//! side ([`runs`]).

pub mod chain;
pub mod eqs16_24;
pub mod equations;
pub mod fixed_rotor;
pub mod runs;
pub mod twin;
