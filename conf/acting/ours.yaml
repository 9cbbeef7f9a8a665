# The quick reproduction's acting in evaluation (BENCHMARKS.md, "Acting"): decide to move before
# where, and stop after a look once the predictor is 99% sure. No rule that holds only in the
# paper's world of two objects (acting=two_objects adds one). Changes no training.
greedy_moves: move_or_stop  # how the move policy acts greedily: argmax | move_or_stop (stop unless both moves together are likelier)
stop_when_sure: 0.99  # stop where the predictor is surer of its answer than this (1.0: never)
stop_when_sure_from: 1  # that rule only from the view after this many moves on (0: every view)
stop_when_named: 20.0  # stop where more than this many other objects are named and the answer is no (20.0: never; acting=two_objects)
