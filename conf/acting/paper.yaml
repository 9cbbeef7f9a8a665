# The paper's acting in evaluation: the likeliest of the move policy's three actions, no stopping rule.
# Training samples its moves, so nothing here changes training.
greedy_moves: argmax  # how the move policy acts greedily: argmax | move_or_stop
stop_when_sure: 1.0  # stop where the predictor is surer of its answer than this (1.0: never)
stop_when_sure_from: 0  # that rule only from the view after this many moves on (0: every view)
stop_when_named: 20.0  # stop where more than this many other objects are named and the answer is no (20.0: never)
