//! The code the virtual rigs share, each piece in one place: the 2-DOF table
//! (`table/`), the 6-DOF CUBE (`cube6/`) and the state-space rig use these modules,
//! and these modules use none of the rigs.

pub(crate) mod acquisition;
pub(crate) mod check;
pub(crate) mod controller;
pub(crate) mod hydraulics;
pub(crate) mod lti;
pub(crate) mod modal;
pub(crate) mod rigfile;
pub(crate) mod square_wave;
pub(crate) mod streams;
