// tinygltf's implementation, compiled from Debian's header (libtinygltf-dev) in this one
// translation unit: Debian's prebuilt libtinygltf.so does not match the layout its own
// header declares (its TinyGLTF destructor, inlined here, freed a callback pointer as a
// string), so natmo builds the code it runs from the header it includes. Images are not
// decoded (natmo reads motion), so no stb_image.
#include "core/motion/tinygltf_config.h"

#define TINYGLTF_IMPLEMENTATION
#include <tiny_gltf.h>
