//! The one error type of the pipeline: it says whether the input was at fault.

/// What went wrong. The message is one line, naming the file or field at fault, with the
/// context it was met in (`finishing out/results: …`).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum Error {
    /// The caller's input is at fault: a scenario, dataset or results directory that is
    /// missing or malformed, an output that exists already, an option out of range. The
    /// command-line tool exits with code 2 on these.
    #[error("{0}")]
    BadInput(String),
    /// Anything else: an I/O failure while writing, no graphics adapter, a bug.
    #[error("{0}")]
    Failed(String),
}

impl Error {
    /// Whether the caller's input is at fault ([`Error::BadInput`]).
    pub fn is_bad_input(&self) -> bool {
        matches!(self, Self::BadInput(_))
    }

    /// The message, without the kind.
    pub fn message(&self) -> &str {
        match self {
            Self::BadInput(m) | Self::Failed(m) => m,
        }
    }
}

/// The pipeline's result type.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Inside the crate errors travel as `anyhow` chains (with context added on the way); at the
/// public boundary a chain becomes one line, bad input wherever in the chain it was marked.
impl From<anyhow::Error> for Error {
    fn from(err: anyhow::Error) -> Self {
        let message = format!("{err:#}").replace('\n', " ");
        let bad = err
            .chain()
            .any(|c| c.downcast_ref::<Self>().is_some_and(Self::is_bad_input));
        if bad {
            Self::BadInput(message)
        } else {
            Self::Failed(message)
        }
    }
}

/// Marks an error as the caller's input's fault, keeping its message: wherever it travels in an
/// `anyhow` chain afterwards, converting the chain to [`Error`] gives [`Error::BadInput`]. The
/// command line and `nekton-view` mark their own input errors with it too.
pub fn bad_input(err: impl Into<anyhow::Error>) -> anyhow::Error {
    let err = err.into();
    anyhow::Error::new(Error::BadInput(format!("{err:#}")))
}

#[cfg(test)]
mod tests {
    use super::*;
    use anyhow::Context as _;

    #[test]
    fn bad_input_survives_context_and_failures_stay_failures() {
        let inner: anyhow::Result<()> = Err(bad_input(anyhow::anyhow!("x.csv: line 3: bad")));
        let e = Error::from(inner.context("reading the dataset").unwrap_err());
        assert_eq!(
            e,
            Error::BadInput("reading the dataset: x.csv: line 3: bad".into())
        );
        let other = Error::from(anyhow::anyhow!("disk full").context("writing out/"));
        assert_eq!(other, Error::Failed("writing out/: disk full".into()));
        assert!(!other.is_bad_input());
        assert_eq!(other.message(), "writing out/: disk full");
    }
}
