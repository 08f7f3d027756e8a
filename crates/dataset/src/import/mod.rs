//! Importers: recorded multi-robot datasets converted into DATASET/ (format version 3).
//!
//! Each importer reads its source's own files, handles and counts the source's known
//! pitfalls, and writes a dataset atomically with [`DatasetWriter`](crate::DatasetWriter),
//! the manifest's `recording` saying where it came from, its time epoch and the link model
//! that `comm/links.csv` was drawn from (recordings have no acoustic links of their own).
//! Bad input is an error at `file:line:field`, never a panic.

mod links;
pub mod mrclam;
mod source;

#[cfg(test)]
mod tests;
