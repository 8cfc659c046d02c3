import torch

# Tests share two cores with each other and with whatever else runs here.
torch.set_num_threads(1)
