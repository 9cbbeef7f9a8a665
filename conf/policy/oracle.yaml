# ground truth moves; evaluation only (an upper bound), never trained on
name: oracle
