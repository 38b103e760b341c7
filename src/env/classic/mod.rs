//! Classic control, matched to gymnasium 1.4 step for step.
