//! RBC optical-tweezers stretching validation (to be written).
