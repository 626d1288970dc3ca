"""The URDF markup screen: declarations found however they are hidden, legal text passes."""

import pytest

from pinodual.models.xml_screen import markup_declaration

ROBOT = '<robot name="r"><link name="a"/></robot>'

REFUSED = {
    "plain_doctype": ('<!DOCTYPE robot [<!ENTITY n "x">]>' + ROBOT, "a DOCTYPE declaration"),
    "lowercase_doctype": ("<!doctype robot>" + ROBOT, "a DOCTYPE declaration"),
    "space_after_bang": ("<! DOCTYPE robot>" + ROBOT, "a DOCTYPE declaration"),
    "entity_alone": ('<!ENTITY n "x">' + ROBOT, "an ENTITY declaration"),
    "pi_hiding_a_comment_opener": ('<?x <!-- ?><!DOCTYPE robot [<!ENTITY n "x">]>' + ROBOT,
                                   "a DOCTYPE declaration at character 11"),
    "attribute_hiding_a_comment_opener": ('<robot name="<!--"><!DOCTYPE r>--></robot>',
                                          "a DOCTYPE declaration"),
    "single_quoted_attribute": ("<robot name='<!--'><!DOCTYPE r>--></robot>",
                                "a DOCTYPE declaration"),
    "after_a_closed_comment": ("<!-- x --><!DOCTYPE robot>" + ROBOT, "a DOCTYPE declaration"),
    "inside_the_robot": ('<robot name="r"><!ELEMENT x ANY></robot>', "an ELEMENT declaration"),
    "attlist": ("<!ATTLIST robot name CDATA #IMPLIED>" + ROBOT, "an ATTLIST declaration"),
    "other_declaration": ("<!FOO>" + ROBOT, "a markup declaration"),
    "unterminated_comment": ("<!-- " + ROBOT, "an unterminated comment at character 0"),
    "unterminated_pi": ('<?xml version="1.0"' + ROBOT, "an unterminated processing instruction"),
    "unterminated_cdata": ('<robot name="r"><![CDATA[ x</robot>', "an unterminated CDATA section"),
    "after_cdata": ('<robot name="r"><![CDATA[ <!-- ]]><!DOCTYPE r></robot>',
                    "a DOCTYPE declaration"),
}


@pytest.mark.parametrize("case", sorted(REFUSED))
def test_declarations_are_found_however_they_are_hidden(case):
    text, phrase = REFUSED[case]
    found = markup_declaration(text)
    assert found is not None and found.startswith(phrase), found


ACCEPTED = {
    "plain": ROBOT,
    "xml_declaration": '<?xml version="1.0" encoding="utf-8"?>\n' + ROBOT,
    "doctype_in_a_comment": "<!-- <!DOCTYPE robot> -->" + ROBOT,
    "doctype_in_a_pi": "<?note <!DOCTYPE robot> ?>" + ROBOT,
    "doctype_in_an_attribute": '<robot name="x&lt;!DOCTYPE">' + '<link name="a"/></robot>',
    "gt_in_an_attribute": '<robot name="a>b"><link name="c"/></robot>',
    "doctype_in_cdata": '<robot name="r"><![CDATA[<!DOCTYPE r>]]></robot>',
    "empty": "",
}


@pytest.mark.parametrize("case", sorted(ACCEPTED))
def test_legal_urdf_text_passes(case):
    assert markup_declaration(ACCEPTED[case]) is None
