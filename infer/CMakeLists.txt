# infer: filled by later issues
