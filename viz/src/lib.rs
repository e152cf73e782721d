//! The rerun recorder process: subscribes to every service of a run and logs it to rerun (issue 5; not built yet).
