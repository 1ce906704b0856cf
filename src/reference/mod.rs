//! The paper's reference systems: the fixed rotor of section 2, the Table 2 twin-body rotors
//! (Figure 3 layout), free chains of Figure-3 joints, and equations (1) and (A10) as printed.

pub mod chain;
pub mod equations;
pub mod fixed_rotor;
pub mod twin;
