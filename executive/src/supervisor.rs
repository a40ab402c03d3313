//! What only the supervisor (the `executive` binary) uses: the recorder that turns the topics
//! into the report in bounded memory.

pub mod recorder;
