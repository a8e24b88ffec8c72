//! MonoViT depth backbone: MPViT-small encoder and HR-Depth-style decoder.
