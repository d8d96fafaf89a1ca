# train: filled by later issues
