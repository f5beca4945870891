//! nif-train
