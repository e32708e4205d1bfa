// The one configuration of tinygltf in natmo (its implementation and every user include
// this first): no image decoding or writing.
#pragma once

#define TINYGLTF_NO_STB_IMAGE
#define TINYGLTF_NO_STB_IMAGE_WRITE
#define TINYGLTF_NO_EXTERNAL_IMAGE
