//! Wind sensing: from pitot samples to the MPC's preview horizon (paper Sections III, IV-B).
