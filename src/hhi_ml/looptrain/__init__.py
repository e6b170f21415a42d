"""Loop training: decoders trained in the closed loop on the states they visit, labelled by the expert."""
