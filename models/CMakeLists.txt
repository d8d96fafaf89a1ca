# models: filled by later issues
