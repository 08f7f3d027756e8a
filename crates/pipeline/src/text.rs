//! Wording of the summaries.

/// `n` and a regular noun (plural: noun + "s", as every count in the summaries is), singular
/// only for exactly 1: `1 robot`, `0 robots`, `2 robots`.
pub fn count<N>(n: N, noun: &str) -> String
where
    N: Copy + std::fmt::Display + PartialEq + From<u8>,
{
    let plural = if n == N::from(1) { "" } else { "s" };
    format!("{n} {noun}{plural}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_are_singular_only_for_one() {
        assert_eq!(count(1_usize, "robot"), "1 robot");
        assert_eq!(count(0_usize, "robot"), "0 robots");
        assert_eq!(count(2_u64, "link slot"), "2 link slots");
    }
}
