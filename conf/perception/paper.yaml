# The paper's perception: two 3x3 convolutions and an average pool on the frozen backbone, the query
# joined in the memory cell; the move policy and its baseline read the memory alone.
fusion: concat  # the head on the backbone's features (roep.choices.FUSIONS)
move_input: memory  # what the move policy and its baseline read: memory = m_t
dropout: 0.18  # dropout before each of the head's layers
