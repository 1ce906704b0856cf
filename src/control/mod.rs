//! Closed loop: sensors, controllers, actuators and the active non-rotating damper.
