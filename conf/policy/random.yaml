# uniform over the allowed moves
name: random
