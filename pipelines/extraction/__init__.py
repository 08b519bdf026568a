"""Building the Parquet feature dataset from frame sequences: the extraction presets
(:mod:`.preset`), the sources and the sequences they expand to (:mod:`.sources`), and the chunked,
resumable extraction with its manifest (:mod:`.extract`). ``extract-features`` is the job."""
