from pats.vocab import Vocabulary, normalise


def test_normalise_folds_case_and_surrounding_punctuation():
    assert normalise("Hell.") == "hell" and normalise("“Jay-Z,”") == "jay-z" and normalise("I'm") == "i'm"
    assert normalise("  two\nwords ") == "two words" and normalise("...") == ""


def test_ids_are_sorted_forms_after_pad_and_unk(tmp_path):
    v = Vocabulary.build(["the", "Cat", "cat.", "a", "!!"])
    assert v.words == ["<pad>", "<unk>", "a", "cat", "the"]
    assert v.ids(["CAT", "the", "dog"]).tolist() == [3, 4, 1]
    v.save(tmp_path / "vocab.txt")
    back = Vocabulary.load(tmp_path / "vocab.txt")
    assert back.words == v.words and back.digest() == v.digest()
    assert Vocabulary.build(["dog"]).digest() != v.digest()
