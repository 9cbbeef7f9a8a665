# stop at once
name: passive
