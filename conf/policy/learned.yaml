# the learned actor: sampled in training, argmax in evaluation
name: learned
