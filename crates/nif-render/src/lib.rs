//! nif-render
