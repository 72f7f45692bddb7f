"""Official object splits of the benchmarks (object names as the datasets spell them)."""

MULTIDEX_TEST = (
    "contactdb+apple",
    "contactdb+camera",
    "contactdb+cylinder_medium",
    "contactdb+rubber_duck",
    "contactdb+door_knob",
    "contactdb+water_bottle",
    "ycb+baseball",
    "ycb+pear",
    "ycb+potted_meat_can",
    "ycb+tomato_soup_can",
)

#: DexGRAB (DexGrasp-Anything's retargeting of GRAB): the loader's explicit test list, 15 objects.
DEXGRAB_TEST = (
    "torusmedium",
    "cylinderlarge",
    "eyeglasses",
    "cylindermedium",
    "camera",
    "pyramidmedium",
    "gamecontroller",
    "duck",
    "pyramidsmall",
    "torussmall",
    "table",
    "wristwatch",
    "coffeemug",
    "rubberduck",
    "cubemiddle",
)

SPLITS = ("all", "train", "test")


def in_split(name: str, split: str, test: set[str] | tuple[str, ...], train: set[str] | None = None) -> bool:
    """Whether object ``name`` belongs to ``split`` given the test list (and an explicit train list
    where the dataset has one; otherwise train = everything not in test)."""
    if split == "all":
        return True
    if split == "test":
        return name in test
    return name in train if train is not None else name not in test
