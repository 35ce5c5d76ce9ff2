"""Pure-PyTorch building blocks of the flow policies (no tracking, no file I/O besides
loading user-supplied pretrained weights): encoders, fusion, action autoencoder, velocity
net, flow matching, future targets, normalisation."""
