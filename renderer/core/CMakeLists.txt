# Math, transforms, sampling, optics, spectra, content hashes: no dependency but the standard
# library (and OpenSSL for SHA-256).
rendernode_folder_library(renderer core
    SOURCES content_hash.cc optics.cc sampling.cc spectrum.cc transform.cc
    PRIVATE OpenSSL::Crypto)
