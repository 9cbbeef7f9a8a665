# Query-conditioned linear detectors, max-pooled, with where each peaks, what the backbone's frozen
# pretraining classifier names in view and how many objects other than the query it names (the
# predictor alone reads the highest count so far); the move policy reads the view beside the memory.
# BENCHMARKS.md, "Perception".
fusion: detect_tally  # the head on the backbone's features (roep.choices.FUSIONS); needs a backbone file with its classifier
move_input: memory_visual  # what the move policy and its baseline read: m_t beside this view's v_t
dropout: 0.18  # dropout before each of the head's layers
