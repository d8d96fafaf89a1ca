# policy: filled by later issues
