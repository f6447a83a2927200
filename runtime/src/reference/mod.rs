//! The generic reference solver: runtime-sized, no generated code.
